"""The check every export script ends with: the ONNX file, run by ONNX Runtime on the CPU, gives
what the torch module gave on the same input, output by output, within `tolerance` (max abs)."""
import sys

import numpy as np


def check_export(path, image, reference, names, tolerance=1e-3):
    """Runs `path` on `image` (a torch tensor) and compares each output with `reference` (torch
    tensors, in the order of `names`); prints each error and exits non-zero on a mismatch."""
    import onnxruntime as ort

    session = ort.InferenceSession(path, providers=["CPUExecutionProvider"])
    outputs = session.run(None, {"image": image.numpy()})
    worst = 0.0
    for out, ref, name in zip(outputs, reference, names):
        err = float(np.abs(out - ref.numpy()).max())
        worst = max(worst, err)
        print(f"{path}: {name} {out.shape} max |onnx - torch| = {err:.2e}")
    if worst > tolerance:
        sys.exit(f"{path}: export mismatch ({worst:.2e} > {tolerance:.0e})")

"""Two exports of one model side by side: time per frame of each (ONNX Runtime, CPU, one intra-op
thread) in the same invocation, the ratio to the first (the reference), and whether their outputs
agree: scores exactly, descriptors after L2-normalising each map pixel (an export may leave that
to the extractor). Input `image` (1, 3, H, W), outputs `scores`, `descriptors`.

    bash scripts/setup-compare-env.sh
    .venv-compare/bin/python scripts/models/compare_onnx.py REFERENCE.onnx OTHER.onnx [--runs 15]
"""
import argparse
import time

import numpy as np
import onnxruntime as ort


def unit(d):
    return d / np.linalg.norm(d, axis=1, keepdims=True)


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("reference")
    ap.add_argument("other")
    ap.add_argument("--runs", type=int, default=15)
    a = ap.parse_args()
    outs, p50 = [], []
    for path in (a.reference, a.other):
        o = ort.SessionOptions()
        o.intra_op_num_threads = 1
        s = ort.InferenceSession(path, o, providers=["CPUExecutionProvider"])
        shape = [d if isinstance(d, int) else 1 for d in s.get_inputs()[0].shape]
        x = np.random.default_rng(0).random(shape, dtype=np.float32)
        outs.append(s.run(None, {"image": x}))
        for _ in range(3):
            s.run(None, {"image": x})
        t = []
        for _ in range(a.runs):
            start = time.perf_counter()
            s.run(None, {"image": x})
            t.append((time.perf_counter() - start) * 1e3)
        p50.append(np.percentile(t, 50))
        print(f"{path}: p50 {p50[-1]:.1f} ms, p90 {np.percentile(t, 90):.1f} ms "
              f"({a.runs} runs), x reference {p50[-1] / p50[0]:.3f}")
    (s0, d0), (s1, d1) = outs
    print(f"scores max difference {float(np.abs(s0 - s1).max()):.3g}")
    print(f"normalised descriptors max difference {float(np.abs(unit(d0) - unit(d1)).max()):.3g}")


if __name__ == "__main__":
    main()

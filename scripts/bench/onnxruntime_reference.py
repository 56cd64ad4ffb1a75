"""The reference for `pixelnav bench perception`: the same ONNX model, the same inputs, run by
ONNX Runtime's Python binding with one thread (model time only, no pre- or post-processing).

argv: model.onnx input_name inputs.f32 N C H W warmup runs  ->  one JSON line of timings (us).
"""
import json
import sys
import time

import numpy as np
import onnxruntime as ort


def main():
    model, name, path = sys.argv[1], sys.argv[2], sys.argv[3]
    n, c, h, w, warm, runs = map(int, sys.argv[4:10])
    x = np.fromfile(path, dtype=np.float32).reshape(n, 1, c, h, w)
    so = ort.SessionOptions()
    so.intra_op_num_threads = 1
    so.add_session_config_entry("session.intra_op.allow_spinning", "0")
    s = ort.InferenceSession(model, so, providers=["CPUExecutionProvider"])
    t = []
    for i in range(warm + runs):
        t0 = time.perf_counter()
        s.run(None, {name: x[i % n]})
        if i >= warm:
            t.append((time.perf_counter() - t0) * 1e6)
    t = np.array(t)
    print(json.dumps({"p50_us": float(np.percentile(t, 50)), "p99_us": float(np.percentile(t, 99)), "count": len(t), "onnxruntime": ort.__version__}))


if __name__ == "__main__":
    main()

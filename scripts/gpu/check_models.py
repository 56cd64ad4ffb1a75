"""Every shipped model under ONNX Runtime's CPU, CUDA and TensorRT providers: time per frame,
agreement with the CPU's outputs, and the nodes TensorRT leaves to another provider (issue 22).

Runs where it can: on a machine without an NVIDIA GPU, or without the onnxruntime-gpu wheel, it
measures the CPU alone and says which provider is missing and why. With a GPU:

    python3 -m venv .venv-gpu
    .venv-gpu/bin/pip install onnxruntime-gpu==1.31.1 'nvidia-cudnn-cu13' ...   # or --no-index --find-links DIR
    .venv-gpu/bin/python scripts/gpu/check_models.py --out docs/results/gpu-DATE

Inputs are seeded random images at each model's declared size (0..1 RGB; ImageNet-normalised for
the traversability network). Agreement: the largest absolute difference of each output against
the CPU's, relative to the CPU output's largest magnitude, must be within --tolerance. Fallbacks:
ONNX Runtime's profile of one run names the provider of every node it ran; under TensorRT, nodes
run by CUDA or the CPU are the ones TensorRT did not take (ALIKED's DeformConv is expected there).
Writes gpu-models.json and gpu-models.md under --out (each written whole, then renamed).
"""
import argparse
import glob
import json
import os
import shutil
import subprocess
import sys
import tempfile
import time

import numpy as np

try:
    import onnxruntime as ort
except ImportError:
    sys.exit("onnxruntime is not installed in this Python (see the docstring: the onnxruntime-gpu wheel)")

PROVIDERS = [
    ("cpu", "CPUExecutionProvider"),
    ("cuda", "CUDAExecutionProvider"),
    ("tensorrt", "TensorrtExecutionProvider"),
]


def gpu_name():
    exe = shutil.which("nvidia-smi")
    if not exe:
        return None
    out = subprocess.run([exe, "--query-gpu=name", "--format=csv,noheader"], capture_output=True, text=True)
    name = out.stdout.strip().splitlines()
    return name[0] if out.returncode == 0 and name else None


def feeds_for(session, seed):
    rng = np.random.default_rng(seed)
    feeds = {}
    for inp in session.get_inputs():
        shape = [d if isinstance(d, int) and d > 0 else {0: 1, 1: 3, 2: 240, 3: 320}.get(i, 1)
                 for i, d in enumerate(inp.shape)]
        x = rng.random(shape, dtype=np.float32)
        if inp.name == "pixel_values":  # SegFormer-style: ImageNet-normalised
            mean = np.array([0.485, 0.456, 0.406], np.float32).reshape(1, 3, 1, 1)
            std = np.array([0.229, 0.224, 0.225], np.float32).reshape(1, 3, 1, 1)
            x = (x - mean) / std
        feeds[inp.name] = x
    return feeds


def open_session(model, provider, profile_dir, threads):
    so = ort.SessionOptions()
    so.intra_op_num_threads = threads
    so.enable_profiling = True
    so.profile_file_prefix = os.path.join(profile_dir, os.path.basename(model) + "-" + provider)
    providers = [provider]
    if provider == "TensorrtExecutionProvider":
        providers = [provider, "CUDAExecutionProvider", "CPUExecutionProvider"]
    elif provider == "CUDAExecutionProvider":
        providers = [provider, "CPUExecutionProvider"]
    return ort.InferenceSession(model, sess_options=so, providers=providers)


def node_providers(profile_path):
    """Nodes run per provider in an ONNX Runtime profile (one entry per node and run)."""
    with open(profile_path) as f:
        events = json.load(f)
    seen = {}
    for e in events:
        args = e.get("args", {})
        if e.get("cat") == "Node" and "provider" in args and e.get("name", "").endswith("_kernel_time"):
            node = e["name"][: -len("_kernel_time")]
            seen.setdefault(args["provider"], {}).setdefault(args.get("op_name", "?"), set()).add(node)
    return {p: {op: len(nodes) for op, nodes in ops.items()} for p, ops in seen.items()}


def measure(model, provider, frames, threads, profile_dir, seed):
    s = open_session(model, provider, profile_dir, threads)
    feeds = feeds_for(s, seed)
    outputs = s.run(None, feeds)  # first run: engine build (TensorRT), profile entry
    for _ in range(2):
        s.run(None, feeds)
    times = []
    for _ in range(frames):
        t0 = time.perf_counter()
        s.run(None, feeds)
        times.append((time.perf_counter() - t0) * 1e3)
    profile = s.end_profiling()
    times.sort()
    pick = lambda q: times[min(len(times) - 1, int(q * len(times)))]
    return {
        "active": s.get_providers(),
        "p50_ms": pick(0.5),
        "p99_ms": pick(0.99),
        "nodes": node_providers(profile),
        "outputs": {o.name: v for o, v in zip(s.get_outputs(), outputs)},
    }


def write_atomic(path, text):
    d = os.path.dirname(path) or "."
    fd, tmp = tempfile.mkstemp(dir=d, prefix=".tmp-")
    with os.fdopen(fd, "w") as f:
        f.write(text)
    os.replace(tmp, path)


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--models", nargs="*", default=None, help="ONNX files (default: models/*.onnx)")
    ap.add_argument("--frames", type=int, default=50)
    ap.add_argument("--threads", type=int, default=1, help="intra-op threads (CPU)")
    ap.add_argument("--tolerance", type=float, default=1e-2,
                    help="largest |GPU - CPU| over the CPU output's largest |value| (TensorRT may use TF32)")
    ap.add_argument("--seed", type=int, default=1)
    ap.add_argument("--out", help="folder for gpu-models.json and gpu-models.md")
    a = ap.parse_args()
    models = a.models if a.models else sorted(glob.glob("models/*.onnx"))
    if not models:
        sys.exit("no models: run from the repository root or pass --models")
    for m in models:
        if not os.path.isfile(m):
            sys.exit(f"{m}: model file not found")
    card = gpu_name()
    available = ort.get_available_providers()
    usable, missing = [], {}
    for key, name in PROVIDERS:
        if name not in available:
            missing[key] = f"{name} is not in this onnxruntime ({ort.__version__}; the onnxruntime-gpu wheel has it)"
        elif key != "cpu" and card is None:
            missing[key] = "no NVIDIA GPU here (nvidia-smi finds none)"
        else:
            usable.append((key, name))
    for key, why in missing.items():
        print(f"{key}: not measured: {why}", file=sys.stderr)

    results = []
    with tempfile.TemporaryDirectory() as profiles:
        for m in models:
            row = {"model": m, "providers": {}}
            cpu = None
            for key, name in usable:
                try:
                    r = measure(m, name, a.frames, a.threads, profiles, a.seed)
                except Exception as e:  # a provider that fails on one model is reported, not fatal
                    row["providers"][key] = {"error": str(e).splitlines()[0]}
                    print(f"{m}: {key}: {str(e).splitlines()[0]}", file=sys.stderr)
                    continue
                outs = r.pop("outputs")
                if key == "cpu":
                    cpu = outs
                elif cpu is not None:
                    r["agreement"] = {}
                    for n, v in outs.items():
                        ref = cpu[n]
                        scale = float(np.abs(ref).max()) or 1.0
                        rel = float(np.abs(v.astype(np.float64) - ref).max()) / scale
                        r["agreement"][n] = {"max_rel_diff": rel, "within": rel <= a.tolerance}
                if key == "tensorrt":
                    r["fallback_nodes"] = {p: ops for p, ops in r["nodes"].items() if p != "TensorrtExecutionProvider"}
                row["providers"][key] = r
                print(f"{m}: {key}: p50 {r['p50_ms']:.2f} ms, p99 {r['p99_ms']:.2f} ms", file=sys.stderr)
            results.append(row)

    report = {"gpu": card, "onnxruntime": ort.__version__, "available_providers": available,
              "not_measured": missing, "frames": a.frames, "threads": a.threads,
              "tolerance": a.tolerance, "models": results}
    lines = [f"GPU: {card or 'none'}; onnxruntime {ort.__version__}; {a.frames} runs per model, "
             f"CPU with {a.threads} thread(s); agreement: max |GPU - CPU| / max |CPU| <= {a.tolerance}", "",
             "| model | CPU p50 / p99 ms | CUDA p50 / p99 ms (x CPU) | TensorRT p50 / p99 ms (x CPU) | agree | TensorRT fallbacks |",
             "|---|---|---|---|---|---|"]
    for row in results:
        p = row["providers"]
        cpu50 = p.get("cpu", {}).get("p50_ms")
        cell = lambda k: ("not measured" if k not in p else p[k].get("error") or
                          f"{p[k]['p50_ms']:.2f} / {p[k]['p99_ms']:.2f}" +
                          (f" (x{cpu50 / p[k]['p50_ms']:.1f})" if cpu50 and k != "cpu" else ""))
        agree = all(v["within"] for k in ("cuda", "tensorrt") for v in p.get(k, {}).get("agreement", {}).values())
        measured_gpu = any("agreement" in p.get(k, {}) for k in ("cuda", "tensorrt"))
        fb = p.get("tensorrt", {}).get("fallback_nodes")
        fb_text = "-" if fb is None else ", ".join(f"{prov}: {ops}" for prov, ops in fb.items()) or "none"
        lines.append(f"| {os.path.basename(row['model'])} | {cell('cpu')} | {cell('cuda')} | {cell('tensorrt')} | "
                     f"{('yes' if agree else 'NO') if measured_gpu else '-'} | {fb_text} |")
    text = "\n".join(lines) + "\n"
    print(text)
    if a.out:
        os.makedirs(a.out, exist_ok=True)
        write_atomic(os.path.join(a.out, "gpu-models.json"), json.dumps(report, indent=1) + "\n")
        write_atomic(os.path.join(a.out, "gpu-models.md"), text)
    bad = [r["model"] for r in results for k in ("cuda", "tensorrt")
           for v in r["providers"].get(k, {}).get("agreement", {}).values() if not v["within"]]
    if bad:
        sys.exit(f"outputs disagree with the CPU beyond {a.tolerance}: {sorted(set(bad))}")


if __name__ == "__main__":
    main()

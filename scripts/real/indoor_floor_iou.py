"""Floor IoU of the traversability mask on real indoor photographs with floor labels, no teach run.

For every image of --images with a label of the same name stem in --labels, the label's --floor
value(s) are the floor; `pixelnav inspect traversability IMAGE --gt FLOOR --mode MODE --json`
gives the IoU of the mask (white = traversable) against it. Beside it the trivial mask (the lower
half of the image, where a floor mostly is) as a reference. Such photos with labels are rare in
public repositories and their licences mostly unknown or non-commercial, so none is in the
repository and this is no test: point it at a copy.

    .venv-compare/bin/python scripts/real/indoor_floor_iou.py --images DIR --labels DIR \
        --floor 255 --out OUT [--mode network] [--method config/method.toml]

Writes OUT/floor-iou.json and OUT/floor-iou.md (per image, mean and median per mode) and the
binary floor masks it made (OUT/gt/).
"""
import argparse
import json
import os
import statistics
import subprocess
import sys

import numpy as np
from PIL import Image

PIXELNAV = os.environ.get("PIXELNAV", "target/release/pixelnav")
IMAGE_EXT = (".jpg", ".jpeg", ".png")


def pairs(images, labels):
    by_stem = {os.path.splitext(f)[0]: f for f in os.listdir(labels) if f.endswith(".png")}
    out = []
    for f in sorted(os.listdir(images)):
        stem, ext = os.path.splitext(f)
        if ext.lower() in IMAGE_EXT and stem in by_stem:
            out.append((os.path.join(images, f), os.path.join(labels, by_stem[stem])))
    return out


def iou(a, b):
    union = np.logical_or(a, b).sum()
    return float(np.logical_and(a, b).sum() / union) if union else float("nan")


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--images", required=True)
    ap.add_argument("--labels", required=True)
    ap.add_argument("--floor", required=True, help="label value(s) meaning floor, comma-separated")
    ap.add_argument("--out", required=True)
    ap.add_argument("--mode", action="append", help="network, learned, fused (repeatable)")
    ap.add_argument("--method", default="config/method.toml")
    ap.add_argument("--model", help="a learned head, for --mode learned/fused")
    args = ap.parse_args()
    modes = args.mode or ["network"]
    floor = [int(v) for v in args.floor.split(",")]
    found = pairs(args.images, args.labels)
    if not found:
        sys.exit(f"{args.images}: no image with a label of the same name in {args.labels}")
    os.makedirs(os.path.join(args.out, "gt"), exist_ok=True)
    rows = []
    for n, (image, label) in enumerate(found, 1):
        lab = np.asarray(Image.open(label))
        if lab.ndim != 2:
            sys.exit(f"{label}: expected a one-channel label image, got shape {lab.shape}")
        gt = np.isin(lab, floor)
        gt_path = os.path.join(args.out, "gt", os.path.splitext(os.path.basename(label))[0] + ".png")
        Image.fromarray((gt * 255).astype(np.uint8)).save(gt_path)
        trivial = np.zeros_like(gt)
        trivial[gt.shape[0] // 2:, :] = True
        row = {"image": os.path.basename(image), "floor_fraction": float(gt.mean()),
               "trivial_iou": iou(trivial, gt)}
        for mode in modes:
            cmd = [PIXELNAV, "inspect", "traversability", image, "--gt", gt_path, "--mode", mode,
                   "--method", args.method, "--json"]
            if args.model:
                cmd += ["--model", args.model]
            res = subprocess.run(cmd, capture_output=True, text=True)
            if res.returncode != 0:
                sys.exit(f"{image}: {' '.join(cmd)} failed: {res.stderr.strip()}")
            row[f"{mode}_iou"] = json.loads(res.stdout)["iou"]
        rows.append(row)
        print(f"\r{n}/{len(found)} images", end="", file=sys.stderr, flush=True)
    print(file=sys.stderr)
    keys = [f"{m}_iou" for m in modes] + ["trivial_iou"]
    summary = {k: {"mean": statistics.fmean(r[k] for r in rows),
                   "median": statistics.median(r[k] for r in rows),
                   "at_least_0.6": sum(r[k] >= 0.6 for r in rows)} for k in keys}
    result = {"images": len(rows), "floor": floor, "method": args.method, "summary": summary,
              "rows": rows}
    with open(os.path.join(args.out, "floor-iou.json"), "w") as f:
        json.dump(result, f, indent=1)
    lines = [f"{len(rows)} images of {args.images}, floor = label {args.floor}", "",
             "| mask | mean IoU | median IoU | images with IoU >= 0.6 |", "|---|---|---|---|"]
    for k in keys:
        s = summary[k]
        lines.append(f"| {k[:-4]} | {s['mean']:.3f} | {s['median']:.3f} | {s['at_least_0.6']} |")
    with open(os.path.join(args.out, "floor-iou.md"), "w") as f:
        f.write("\n".join(lines) + "\n")
    print("\n".join(lines))


if __name__ == "__main__":
    main()

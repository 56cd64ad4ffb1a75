"""Relative yaw on pairs of one teach run's frames, against the simulator's true headings.

For frames i and i + k of a teach folder (from `pixelnav sim teach` or `pixelnav eval`, which
keeps `truth.csv` beside the frames), `pixelnav inspect match --json --method METHOD` estimates the
yaw of frame i + k relative to frame i; the truth is the difference of the two headings. A pair is
solved when the estimate is within --tolerance degrees (2 by default, issue 22's criterion); a pair
without an estimate (too few matches, no essential matrix) is unsolved. Only the standard library.

    python3 scripts/compare/taught_pairs_yaw.py --teach OUT/space1/teach \
        --method config/method.toml --method config/method-xfeat.toml
"""
import argparse
import csv
import json
import math
import os
import subprocess
import sys


def percentile(sorted_values, q):
    if not sorted_values:
        return float("nan")
    return sorted_values[min(len(sorted_values) - 1, int(q * len(sorted_values)))]


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--teach", required=True, help="teach folder with frames/ and truth.csv")
    ap.add_argument("--method", action="append", required=True, help="method file (repeatable)")
    ap.add_argument("--robot", default="config/robot.toml",
                    help="robot file whose camera took the frames (tilt and lens)")
    ap.add_argument("--pixelnav", default=os.environ.get("PIXELNAV", "target/release/pixelnav"))
    ap.add_argument("--every", type=int, default=20, help="first frame of a pair every N frames")
    ap.add_argument("--gaps", default="10,25,40", help="frames between the two of a pair")
    ap.add_argument("--tolerance", type=float, default=2.0, help="degrees")
    a = ap.parse_args()

    truth_path = os.path.join(a.teach, "truth.csv")
    try:
        with open(truth_path) as f:
            rows = list(csv.DictReader(f))
        headings = [float(r["heading"]) for r in rows]
    except (OSError, KeyError, ValueError) as e:
        sys.exit(f"{truth_path}: cannot read the true headings ({e})")
    gaps = [int(g) for g in a.gaps.split(",")]
    pairs = [(i, i + k) for i in range(0, len(headings), a.every) for k in gaps if i + k < len(headings)]
    if not pairs:
        sys.exit(f"{a.teach}: no pairs (fewer than {min(gaps) + 1} frames)")

    for method in a.method:
        errors, unsolved = [], []
        for n, (i, j) in enumerate(pairs):
            truth = math.degrees(math.remainder(headings[j] - headings[i], 2 * math.pi))
            frames = [os.path.join(a.teach, "frames", f"{x:06d}.png") for x in (i, j)]
            out = subprocess.run(
                [a.pixelnav, "inspect", "match", *frames, "--json", "--method", method, "--robot", a.robot],
                capture_output=True, text=True,
            )
            if out.returncode != 0:
                sys.exit(f"{method}: pixelnav inspect match failed on {frames}: {out.stderr.strip()}")
            r = json.loads(out.stdout)
            yaw = r.get("yaw_deg")
            err = abs(yaw - truth) if yaw is not None else math.inf
            errors.append(err)
            if err > a.tolerance:
                est = "none" if yaw is None else f"{yaw:+.1f}"
                unsolved.append(f"  {i}->{j}: truth {truth:+.1f}, estimate {est}, {r['matches']} matches")
            print(f"\r{method}: {n + 1}/{len(pairs)} pairs", end="", file=sys.stderr)
        print(file=sys.stderr)
        errors.sort()
        print(
            f"{method}: {len(pairs)} pairs, {len(pairs) - len(unsolved)} solved (|error| <= "
            f"{a.tolerance} deg), error median {percentile(errors, 0.5):.2f} deg, "
            f"p95 {percentile(errors, 0.95):.2f} deg (inf: no estimate)"
        )
        print("\n".join(unsolved))


if __name__ == "__main__":
    main()

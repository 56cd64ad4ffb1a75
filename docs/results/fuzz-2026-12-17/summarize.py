"""Prints the table of README.md in this folder from the two runs' JSON reports beside it.

    python3 docs/results/fuzz-2026-12-17/summarize.py
"""
import json
import pathlib

HERE = pathlib.Path(__file__).parent
reports = [r for f in ("run-a.json", "run-b.json") for r in json.loads((HERE / f).read_text())]
order = ["graph", "tum", "timestamps", "camera-info", "robot", "world", "method", "pipeline",
         "mjpeg", "yuyv", "set-point", "can-feedback", "trace-line"]
reports.sort(key=lambda r: order.index(r["reader"]))
print("| reader | reads | damaged inputs | kept regressions | panics | crashes | inputs/s |")
print("|---|---|---|---|---|---|---|")
for r in reports:
    print(f"| {r['reader']} | {r['reads']} | {r['inputs']:,} | {r['regressions']} "
          f"| {len(r['panics'])} | {len(r['crashes'])} | {r['inputs_per_s']:,.0f} |")

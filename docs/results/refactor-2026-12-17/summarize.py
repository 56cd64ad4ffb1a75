"""Prints the tables of README.md in this folder from the raw outputs beside it.

    python3 docs/results/refactor-2026-12-17/summarize.py
"""
import json
import pathlib
import statistics

HERE = pathlib.Path(__file__).parent
BUILDS = ["before", "after"]


def load(name):
    return json.loads((HERE / "raw" / name).read_text())


def median_of(files, pick):
    return statistics.median(pick(load(f)) for f in files)


def files(prefix, build):
    return sorted(p.name for p in (HERE / "raw").glob(f"{prefix}-{build}-*.json"))


print("| build | method | outcome | time | ADC | AIC | TDCR | AF | GRR |")
print("|---|---|---|---|---|---|---|---|---|")
for b in BUILDS:
    res = load(f"eval-{b}-results.json")
    for row, run in zip(res["space1"], res["runs"]):
        m = row["metrics"]
        print(
            f"| {b} | {row['method']} | {run['outcome']} | {run['time_s']:.0f} s | {m['adc']:.0f} "
            f"| {m['aic']:.0f} | {m['tdcr']:.0f} | {m['af']:.0f} | {m['grr']:.0f} |"
        )
print()
print("| benchmark (p50, median of the runs) | before | after | after / before |")
print("|---|---|---|---|")
rows = []
for case in ["nav2 defaults", "shipped config"]:
    for threads in ["all_threads", "single_thread"]:
        pick = lambda d, c=case, t=threads: next(x for x in d["cases"] if x["name"] == c)[t]["p50_us"]
        rows.append((f"mppi, {case}, {threads.replace('_', ' ')} (us)", pick, "mppi"))
rows.append(("mppi, full control step, shipped (us)", lambda d: d["full_control_step_shipped"]["p50_us"], "mppi"))
for stage in [
    "traversability (frame -> mask)",
    "features (frame -> keypoints, global)",
    "subgoal (match, essential, ray)",
    "  the same, the paper's steps alone",
    "subgoal ray, every detour ray searched",
]:
    def pick(d, s=stage):
        hit = [x for x in d["stages"] if x["stage"] == s]
        return hit[0]["latency"]["p50_us"] / 1000 if hit else None
    rows.append((f"perception, {stage.strip()} (ms)", pick, "perception"))
rows.append(("graph, localize against 100k nodes (ms)", lambda d: d["localize"]["p50_us"] / 1000, "graph"))
rows.append(("graph, plain f32 scan (ms)", lambda d: d["plain_f32_scan"]["p50_us"] / 1000, "graph"))
rows.append(("graph, build 10k-node subset (s)", lambda d: d["grid_subset_s"], "graph"))
for name, pick, prefix in rows:
    vals = []
    for b in BUILDS:
        got = [v for v in (pick(load(f)) for f in files(prefix, b)) if v is not None]
        vals.append(statistics.median(got) if got else None)
    before, after = vals
    ratio = f"{after / before:.2f}" if before and after else "-"
    fmt = lambda v: "-" if v is None else f"{v:.3f}" if v < 1 else f"{v:.2f}" if v < 10 else f"{v:.1f}"
    print(f"| {name} | {fmt(before)} | {fmt(after)} | {ratio} |")

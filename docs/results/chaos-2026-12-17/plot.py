"""Draws chaos.png from a chaos evaluation's results.json: one row per run, each fault at the
time it was injected (x: kill, o: hang), a bar to when the service ran again, coloured by
service; the grey ticks are control steps where the base stopped for lack of a fresh command
(from each run's executed.csv). Needs matplotlib (only for this picture):
python3 plot.py results.json chaos.png"""
import csv
import json
import os
import sys

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402

COLOURS = {
    "traversability": "tab:green",
    "features": "tab:blue",
    "localizer": "tab:purple",
    "subgoal": "tab:orange",
    "controller": "tab:red",
    "teach-repeat": "tab:brown",
}


def watchdog_times(executed_csv):
    """Seconds (from the run's first step) of the steps the base stopped on its watchdog."""
    if not os.path.exists(executed_csv):
        return [], 0.0
    with open(executed_csv) as f:
        rows = list(csv.DictReader(f))
    if not rows:
        return [], 0.0
    t0 = int(rows[0]["executed_ns"])
    stops = [(int(r["executed_ns"]) - t0) / 1e9 for r in rows if r["issued_ns"] == "0"]
    return stops, (int(rows[-1]["executed_ns"]) - t0) / 1e9


def main(results_json, out_png):
    runs = [r for r in json.load(open(results_json))["runs"] if r.get("chaos")]
    base = os.path.dirname(os.path.abspath(results_json))
    fig, ax = plt.subplots(figsize=(11, 0.55 * len(runs) + 1.6))
    labels = []
    for i, r in enumerate(runs):
        y = len(runs) - i
        labels.append((y, f"{r['method']} trial {r['trial']}: {r['outcome'].replace('_', ' ')}"))
        run_dir = os.path.join(base, r["space"], r["scenario"], f"trial{r['trial']}", r["method"])
        stops, _ = watchdog_times(os.path.join(run_dir, "executed.csv"))
        ax.plot(stops, [y - 0.32] * len(stops), "|", color="0.6", markersize=6)
        for f in r["chaos"]["faults"]:
            c = COLOURS.get(f["service"], "black")
            end = f["recovered_after_s"] if f["recovered_after_s"] is not None else f["run_left_s"]
            ax.plot([f["at_s"], f["at_s"] + end], [y, y], color=c, linewidth=5, alpha=0.45,
                    solid_capstyle="butt")
            ax.plot(f["at_s"], y, "x" if f["kind"] == "kill" else "o", color=c, markersize=7,
                    markerfacecolor="none" if f["kind"] == "hang" else c)
    ax.set_yticks([y for y, _ in labels], [t for _, t in labels])
    ax.set_xlabel("seconds since the pipeline came up; x: SIGKILL, o: SIGSTOP, bar: until the "
                  "service ran again; grey: the base stopped by its watchdog")
    for name, c in COLOURS.items():
        ax.plot([], [], color=c, linewidth=5, alpha=0.6, label=name)
    ax.legend(loc="upper center", bbox_to_anchor=(0.5, 1.0 + 0.9 / len(runs)), ncol=6,
              fontsize=8, frameon=False)
    ax.set_ylim(0.4, len(runs) + 0.6)
    ax.grid(axis="x", alpha=0.3)
    fig.tight_layout()
    fig.savefig(out_png, dpi=110)


if __name__ == "__main__":
    main(sys.argv[1] if len(sys.argv) > 1 else "results.json",
         sys.argv[2] if len(sys.argv) > 2 else "chaos.png")

"""Summarizes a chaos evaluation's results.json (pixelnav eval ... --chaos S) into the figures
the README quotes. Usage: python3 summarize.py results.json"""
import json
import sys


def main(path):
    runs = json.load(open(path))["runs"]
    chaos = [r for r in runs if r.get("chaos")]
    faults = [f for r in chaos for f in r["chaos"]["faults"]]
    hangs = [f for f in faults if f["kind"] == "hang"]
    kills = [f for f in faults if f["kind"] == "kill"]
    liveness = chaos[0]["chaos"]["liveness_timeout_s"]

    def q(xs, p):
        xs = sorted(xs)
        return xs[min(len(xs) - 1, int(p * (len(xs) - 1) + 0.5))] if xs else float("nan")

    rec_kill = [f["recovered_after_s"] for f in kills if f["recovered_after_s"] is not None]
    rec_hang = [f["recovered_after_s"] for f in hangs if f["recovered_after_s"] is not None]
    det_hang = [f["detected_after_s"] for f in hangs if f["detected_after_s"] is not None]
    print(f"runs: {len(chaos)}, goal reached: {sum(r['outcome'] == 'goal_reached' or r['outcome'] == 'GoalReached' for r in chaos)}")
    print(f"faults: {len(faults)} ({len(kills)} kills, {len(hangs)} hangs), by service: "
          + ", ".join(f"{s} {sum(f['service'] == s for f in faults)}"
                      for s in sorted({f['service'] for f in faults})))
    print(f"unrecovered at the run's end: {sum(r['chaos']['unrecovered'] for r in chaos)}")
    print(f"hangs seen later than the liveness timeout ({liveness} s) + 0.2 s: "
          f"{sum(r['chaos']['hangs_detected_late'] for r in chaos)}")
    print(f"hang detected after: median {q(det_hang, 0.5):.2f} s, max {max(det_hang):.2f} s")
    print(f"recovery after a kill: median {q(rec_kill, 0.5):.2f} s, max {max(rec_kill):.2f} s")
    print(f"recovery after a hang: median {q(rec_hang, 0.5):.2f} s, max {max(rec_hang):.2f} s")
    ex = [r["chaos"]["executed"] for r in chaos]
    print(f"moving: {sum(e['moving_s'] for e in ex):.1f} s; on a stale command: "
          f"{sum(e['stale_moving_s'] for e in ex):.1f} s; oldest command moved on: "
          f"{max(e['max_moving_age_s'] for e in ex):.3f} s; watchdog stops: "
          f"{sum(e['watchdog_steps'] for e in ex)} steps")
    for r in chaos:
        c = r["chaos"]
        print(f"  {r['method']:9} trial {r['trial']}: {r['outcome']} in {r['time_s']:.0f} s, "
              f"DC {r['direct_collisions']} IC {r['indirect_collisions']}, freezes {r['freezes']}; "
              f"{c['kills']} kills, {c['hangs']} hangs, max recovery {c['max_recovery_s'] or 0:.2f} s, "
              f"stale motion {c['executed']['stale_moving_s']:.1f} s")


if __name__ == "__main__":
    main(sys.argv[1] if len(sys.argv) > 1 else "results.json")

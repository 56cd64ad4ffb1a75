#!/usr/bin/env python3
"""A screenshot of the rerun viewer (the pinned rerun-sdk wheel's) showing a session's .rrd,
rendered in software: the viewer runs headless (no display, no GPU) on Mesa's lavapipe Vulkan
driver (Debian's mesa-vulkan-drivers), and hands its picture over its gRPC connection. The layout is a blueprint written here (`session.rbl` beside the
output): the camera with the mask, the subgoal ray and pixel; the top view of the odometry path;
the taught graph with the localized and subgoal nodes;
latency, commands and matching as time series; the subgoal stage's status log. With `--frame N`
the recording is cut before frame N (`rerun rrd split`) and the viewer, following, draws that
moment; otherwise its last.

Why not a window under Xvfb: the viewer draws there, but lavapipe's Vulkan presentation never
reaches Xvfb's (nor Xvnc's) framebuffer, so a grab of the screen is black; and the pointer, in
the middle of a virtual screen, raises tooltips. The picture read back from the renderer is the
same either way.

Set up with `bash scripts/setup-rerun-env.sh`, run with
`.venv-rerun/bin/python scripts/record/rerun_screenshot.py SESSION.rrd OUT.png [--frame N]`, or,
to watch a run stream live, `... --live OUT.png --after SECONDS -- ./target/release/pixelnav demo`.
"""
import os
import signal
import socket
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import rerun.blueprint as rrb
from PIL import Image
from rerun.experimental import ViewerClient

APP_ID = "pixelnav"  # the recorder's application id: a blueprint applies to its recordings
SIZE = (1600, 1000)


def blueprint():
    return rrb.Blueprint(
        rrb.Horizontal(
            rrb.Vertical(
                rrb.Spatial2DView(origin="/camera", name="camera: frame, mask, matches (green inlier, red outlier), subgoal ray and pixel"),
                rrb.Horizontal(
                    rrb.Spatial2DView(origin="/top", name="top view (m): path, rollouts chosen (orange), sampled"),
                    rrb.Spatial2DView(origin="/graph", name="taught graph: localized (red) and its trail, subgoal (green)"),
                ),
                row_shares=[3, 2],
            ),
            rrb.Vertical(
                rrb.TimeSeriesView(origin="/latency", name="per-stage latency (ms)"),
                rrb.TimeSeriesView(origin="/command", name="command v (m/s), w (rad/s)"),
                rrb.TimeSeriesView(origin="/matching", name="matching: matches, inliers, alpha (deg)"),
                rrb.TextLogView(origin="/status", name="subgoal status"),
            ),
            column_shares=[3, 2],
        ),
        rrb.TimePanel(timeline="frame", play_state="following"),
        collapse_panels=True,
    )


def main():
    args = sys.argv[1:]
    if args[:1] == ["--live"]:
        return live(args[1:])
    frame = None
    if len(args) == 4 and args[2] == "--frame" and args[3].isdigit():
        frame = int(args[3])
        args = args[:2]
    if len(args) != 2:
        sys.exit("usage: rerun_screenshot.py SESSION.rrd OUT.png [--frame N]")
    rrd, out = Path(args[0]), Path(args[1])
    if not rrd.is_file():
        sys.exit(f"{rrd}: no such recording")
    with tempfile.TemporaryDirectory() as work:
        if frame is not None:
            rrd = cut_before(rrd, frame, Path(work))
        shoot(rrd, out)


def cut_before(rrd, frame, work):
    """The part of `rrd` before frame `frame` (static data included)."""
    viewer = Path(sys.executable).with_name("rerun")
    done = subprocess.run([str(viewer), "rrd", "split", "--output-dir", str(work), "--timeline", "frame",
                           "--time", str(frame), str(rrd)], capture_output=True, text=True)
    parts = sorted(work.glob(f"*_0__{frame}.rrd"))
    if done.returncode != 0 or not parts:
        sys.exit(f"rerun rrd split {rrd} at frame {frame}: {done.stderr.strip()[-500:]}")
    return parts[0]


def live(args):
    """`--live OUT.png --after S -- CMD...`: a headless viewer listens, CMD runs with
    `--rerun-connect URL` added (a `pixelnav demo` or `eval`), and the screenshot is taken S
    seconds in, while the run streams."""
    if len(args) < 5 or args[1] != "--after" or args[3] != "--":
        sys.exit("usage: rerun_screenshot.py --live OUT.png --after SECONDS -- CMD...")
    out, after, command = Path(args[0]), float(args[2]), args[4:]

    def streamed(port):
        url = f"rerun+http://127.0.0.1:{port}/proxy"
        run = subprocess.Popen([*command, "--rerun-connect", url])
        time.sleep(after)
        if run.poll() is not None:
            sys.exit(f"{command[0]} ended ({run.returncode}) before the screenshot")
        return run

    run = shoot(None, out, streamed)
    sys.exit(run.wait())


def shoot(rrd, out, before=None):
    """Opens `rrd` (or nothing) in a headless viewer, runs `before(port)` once it has loaded,
    and saves the viewer's picture to `out`; returns what `before` returned."""
    rbl = out.with_suffix(".rbl")
    blueprint().save(APP_ID, rbl)
    port = free_port()
    result = None
    with tempfile.TemporaryDirectory() as home:
        # A fresh HOME: the viewer restores the layout it last showed for an application id,
        # which would override the blueprint.
        env = dict(os.environ, HOME=home, XDG_RUNTIME_DIR=home, RERUN_ANALYTICS="false", CI="1")
        viewer = Path(sys.executable).with_name("rerun")
        log = open(out.with_suffix(".viewer.log"), "w")
        files = [str(rrd)] if rrd else []
        # Its own process group: the `rerun` entry point is a Python wrapper around the viewer
        # binary, and ending the wrapper alone leaves the viewer running.
        proc = subprocess.Popen([str(viewer), "--headless", "--port", str(port),
                                 "--window-size", f"{SIZE[0]}x{SIZE[1]}", *files, str(rbl)],
                                env=env, stdout=log, stderr=log, start_new_session=True)
        try:
            wait_loaded(proc, rrd)
            if before:
                result = before(port)
            client = ViewerClient.connect(f"rerun+http://127.0.0.1:{port}/proxy")
            out.unlink(missing_ok=True)
            client.save_screenshot(str(out))
            picture = wait_written(out)
        finally:
            os.killpg(proc.pid, signal.SIGTERM)
            proc.wait()
    print(f"{out}: {picture.size[0]}x{picture.size[1]}, blueprint {rbl}")
    return result


def wait_written(out):
    """The screenshot, once the viewer has finished writing it (it writes after answering)."""
    for _ in range(120):
        try:
            picture = Image.open(out)
            picture.load()
            return picture
        except (OSError, SyntaxError):
            time.sleep(0.5)
    sys.exit(f"the viewer wrote no complete screenshot to {out}")


def free_port():
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def wait_loaded(proc, rrd):
    """Gives the viewer time to load the file: about 10 MB/s on two cores with lavapipe, and
    a few seconds to lay the views out."""
    time.sleep(5 + (rrd.stat().st_size / 10e6 if rrd else 0))
    if proc.poll() is not None:
        sys.exit(f"the viewer exited ({proc.returncode}) before the screenshot")


if __name__ == "__main__":
    main()

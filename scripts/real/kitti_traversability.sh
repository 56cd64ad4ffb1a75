#!/usr/bin/env bash
# Traversability learned from a real drive: a KITTI odometry sequence's frames and poses. The
# first LEARN frames teach the head (`pixelnav traversability learn`); the frames after them,
# never learned from, are checked (`pixelnav traversability check`): how much of the road the car
# went on to drive over is traversable, how much above the horizon; the shipped network and the
# trivial mask beside it. KITTI is CC BY-NC-SA 3.0, so no frame is in the repository and this is
# no test: point it at a copy.
#
#   bash scripts/real/kitti_traversability.sh KITTI_DIR OUT
#
# KITTI_DIR holds images/NNNNNN.png (cam0), poses.txt (KITTI's 3x4 camera-to-world per frame)
# and optionally times.txt. Environment: LEARN (31), ROBOT (config/robot-car.toml: sequences
# 04-12's cam0 calibration, 1.65 m up, 1.6 m wide).
set -euo pipefail
src=${1:?usage: kitti_traversability.sh KITTI_DIR OUT}
out=${2:?usage: kitti_traversability.sh KITTI_DIR OUT}
bin=${PIXELNAV:-target/release/pixelnav}
robot=${ROBOT:-config/robot-car.toml}
learn=${LEARN:-31}
for f in "$src/poses.txt" "$src/images"; do
  [ -e "$f" ] || { echo "$f: missing (see the header of $0)" >&2; exit 2; }
done
mkdir -p "$out/learn-images"
times=()
[ -f "$src/times.txt" ] && times=("$src/times.txt")
python3 scripts/real/kitti_to_tum.py "$src/poses.txt" "${times[@]}" > "$out/trajectory.tum"
rm -f "$out"/learn-images/*
ls "$src/images" | sort | head -n "$learn" | while read -r f; do
  ln -s "$(cd "$src/images" && pwd)/$f" "$out/learn-images/$f"
done
head -n "$learn" "$out/trajectory.tum" > "$out/learn.tum"
"$bin" traversability learn --images "$out/learn-images" --trajectory "$out/learn.tum" \
  --robot "$robot" --out "$out/head.json" --labels-out "$out/labels.png" --quiet | tee "$out/learn.txt"
for mode in learned network; do
  "$bin" traversability check --images "$src/images" --trajectory "$out/trajectory.tum" \
    --from "$learn" --robot "$robot" --model "$out/head.json" --mode "$mode" \
    --out "$out/check-$mode.png" --json > "$out/check-$mode.json"
  echo "$mode: $(cat "$out/check-$mode.json")"
done

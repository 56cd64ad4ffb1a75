#!/usr/bin/env bash
# Renders the development worlds' route views (perturbation 1) through four cameras and scores the
# shipped network with the level view on (config/method.toml) and off. Writes scores.jsonl here,
# or to the file given as its argument.
set -euo pipefail
cd "$(dirname "$0")/../../.."
R=docs/results/level-view-2026-12-24
P=target/release/pixelnav
OUT=${1:-$R/scores.jsonl}
D=$(mktemp -d)
: > "$OUT"
for cam in robot:config/robot.toml pitch-only:$R/robot-pitch-only.toml distortion-only:$R/robot-distortion-only.toml realistic:config/robot-realistic.toml; do
  name=${cam%%:*}; robot=${cam#*:}
  $P sim dataset --world config/worlds/space1.toml --world config/worlds/space2.toml --robot "$robot" \
     --count 100 --along-route --perturbation perturbation-1 --seed 3 --out "$D/$name" > /dev/null
  for method in on:config/method.toml off:$R/method-level-camera-off.toml; do
    m=${method%%:*}; file=${method#*:}
    s=$($P traversability score --dataset "$D/$name" --robot "$robot" --method "$file" --json)
    echo "{\"camera\":\"$name\",\"level_camera\":\"$m\",\"score\":$s}" >> "$OUT"
  done
done
rm -rf "$D"

#!/usr/bin/env bash
# Learned traversability against ground truth, per world: teach the world's route
# (`pixelnav sim teach`), learn the head from that run (`pixelnav traversability learn`), render
# route views with the perturbation's new obstacles (`pixelnav sim dataset --along-route`), and
# score the network, the learned head and their fusion on them (`pixelnav traversability score`).
#
#   bash scripts/traversability/score_worlds.sh OUT WORLD.toml [WORLD.toml ...]
#
# Environment: ROBOT (config/robot.toml), METHOD (config/method.toml), FRAMES (40),
# PERTURBATION (perturbation-1), SEED (7). Writes OUT/NAME/{teach,head.json,labels.png,views,
# score.json} and OUT/summary.json.
set -euo pipefail
out=${1:?usage: score_worlds.sh OUT WORLD.toml ...}
shift
[ $# -gt 0 ] || { echo "give at least one world file" >&2; exit 2; }
bin=${PIXELNAV:-target/release/pixelnav}
robot=${ROBOT:-config/robot.toml}
method=${METHOD:-config/method.toml}
frames=${FRAMES:-40}
perturbation=${PERTURBATION:-perturbation-1}
seed=${SEED:-7}
mkdir -p "$out"
for world in "$@"; do
  [ -f "$world" ] || { echo "$world: no such world file" >&2; exit 2; }
  name=$(basename "$world" .toml)
  d="$out/$name"
  rm -rf "$d" && mkdir -p "$d"
  "$bin" sim teach --world "$world" --robot "$robot" --out "$d/teach" --quiet
  "$bin" traversability learn --teach "$d/teach" --robot "$robot" --method "$method" \
    --out "$d/head.json" --labels-out "$d/labels.png" --quiet | tee "$d/learn.txt"
  "$bin" sim dataset --world "$world" --robot "$robot" --count "$frames" --seed "$seed" \
    --along-route --perturbation "$perturbation" --out "$d/views" > /dev/null
  "$bin" traversability score --dataset "$d/views" --model "$d/head.json" --method "$method" \
    --json > "$d/score.json.tmp" && mv "$d/score.json.tmp" "$d/score.json"
  echo "$name: $(cat "$d/score.json")"
done
python3 - "$out" "$@" <<'PY'
import json, os, sys
out, worlds = sys.argv[1], sys.argv[2:]
summary = {}
for w in worlds:
    name = os.path.basename(w)[:-5]
    score = json.load(open(os.path.join(out, name, "score.json")))
    head = json.load(open(os.path.join(out, name, "head.json")))
    summary[name] = {"modes": score["modes"], "training": head["training"]}
tmp = os.path.join(out, "summary.json.tmp")
json.dump(summary, open(tmp, "w"), indent=1)
os.replace(tmp, os.path.join(out, "summary.json"))
PY

#!/usr/bin/env bash
# The traversability prior (models/traversability-prior.json): the learned head of
# `pixelnav traversability learn`, fitted on rendered frames with their true masks instead of a
# teach run, over the shipped XFeat's dense map (pre-trained on real photographs). For a robot
# that has not been taught yet (`[traversability] mode = "learned"`, `learned_model` this file).
#
#   bash scripts/models/make_traversability_prior.sh [OUT]      # default models/traversability-prior.json
#
# Data: the three training worlds and the two development worlds (never config/worlds/test/),
# 300 frames each, with the shipped network's domain randomisation (models/README.md). About
# 25 s of rendering and 40 s of learning on a 2-core VM. Deterministic but for the timings the
# file records (features_s, fit_s): the weights come out the same, the sha256 does not.
set -euo pipefail
out=${1:-models/traversability-prior.json}
bin=${PIXELNAV:-target/release/pixelnav}
[ -x "$bin" ] || cargo build --release -p pixelnav
data=.cache/traversability-prior-data
w=config/worlds
rm -rf "$data"
"$bin" sim dataset --world $w/training/office.toml --world $w/training/warehouse.toml \
    --world $w/training/lobby.toml --world $w/space1.toml --world $w/space2.toml \
    --count 300 --vary-appearance --floor-patches 3 --whole-floor 0.4 --seed 7 --out "$data"
"$bin" traversability learn --dataset "$data" --method config/method.toml --out "$out" \
    --labels-out "$data/labels.png"

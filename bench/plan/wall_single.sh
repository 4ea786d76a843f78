#!/usr/bin/env bash
# The Wall-Single planning table from a clean checkout, in one command (from the repository root):
#   bash bench/plan/wall_single.sh
# Data: EPISODES (default 1920, BENCHMARKS.md's count; the first table used 400) episodes of 60 steps of the scripted expert with N(0, 2^2) action
# noise (clipped to [-1, 1]), seeds 0..EPISODES-1: random actions almost never reach a goal, so
# the event heads would see no positive window (docs/LEARN.md, Wall-Single). Three model seeds
# (0, 1, 2) of bench/plan/wall_single_train.json (the blurred-PCA encoder, 10 dynamics epochs, the
# model docs/LEARN.md measured), each trained on one thread (--jobs 1: bit-identical on any
# machine); then bench/plan/wall_single.toml. Every step is skipped when its output exists, so
# an interrupted run resumes (bench-plan resumes from the episodes its DIR already holds).
set -euo pipefail
OUT=target/bench-plan/wall_single
SPEC=specs/navigation/wall_single.bddl
EPISODES=${EPISODES:-1920}
cargo build --release -p evwm-cli
EVWM=${CARGO_TARGET_DIR:-target}/release/evwm
mkdir -p "$OUT"
if [ ! -f "$OUT/data/dataset.json" ]; then
  "$EVWM" dataset "$SPEC" --policy expert --noise 2.0 --episodes "$EPISODES" --seed 0 --images -o "$OUT/data"
fi
for s in 0 1 2; do
  if [ ! -f "$OUT/model_s$s.safetensors" ]; then
    "$EVWM" train "$SPEC" --data "$OUT/data" -o "$OUT/model_s$s.safetensors" --seed "$s" --jobs 1 --config bench/plan/wall_single_train.json
  fi
done
"$EVWM" bench-plan bench/plan/wall_single.toml -o "$OUT/table"

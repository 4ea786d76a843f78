#!/usr/bin/env bash
# The rope planning table from a clean checkout, in one command (from the repository root):
#   bash bench/plan/rope.sh
# Data: EPISODES (default 1000, BENCHMARKS.md's size) episodes of 40 strokes of the rope's
# scripted stroke controller with N(0, 0.07^2) action noise (clipped to [-1, 1]), seeds
# 0..EPISODES-1, so that 57% of them end on the goal and the heads see windows of both kinds
# (random strokes never reach a goal). The same episodes are the retrieval set of the
# retrieval rows. Three model seeds (0, 1, 2) of bench/plan/rope_train.json (blurred PCA of 64
# features, one frame of history, frameskip 1: one stroke is one model step), each trained on
# one thread (--jobs 1: bit-identical on any machine); then bench/plan/rope.toml. Every step
# is skipped when its output exists, so an interrupted run resumes.
set -euo pipefail
OUT=target/bench-plan/rope
SPEC=specs/rope/push_rope.bddl
EPISODES=${EPISODES:-1000}
cargo build --release -p evwm-cli
EVWM=${CARGO_TARGET_DIR:-target}/release/evwm
mkdir -p "$OUT"
if [ ! -f "$OUT/data/dataset.json" ]; then
  "$EVWM" dataset "$SPEC" --policy expert --noise 0.07 --episodes "$EPISODES" --seed 0 --images -o "$OUT/data"
fi
for s in 0 1 2; do
  if [ ! -f "$OUT/model_s$s.safetensors" ]; then
    "$EVWM" train "$SPEC" --data "$OUT/data" -o "$OUT/model_s$s.safetensors" --seed "$s" --jobs 1 --config bench/plan/rope_train.json
  fi
done
"$EVWM" bench-plan bench/plan/rope.toml -o "$OUT/table"

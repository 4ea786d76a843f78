#!/usr/bin/env bash
# The PointMaze planning tables from a clean checkout, in one command (from the repository root):
#   bash bench/plan/pointmaze.sh          # data, three model seeds, bench/plan/pointmaze.toml
#   bash bench/plan/pointmaze.sh wf       # the same models, bench/plan/pointmaze_wf.toml
#   bash bench/plan/pointmaze.sh 50       # the same models, 50 goals per source and seed
#                                         # (bench/plan/pointmaze_50.toml; the paper's count)
#   bash bench/plan/pointmaze.sh h10 blur    # (blur only) dataset goals at goal H = 10 (pointmaze_h10_blur.toml)
#   bash bench/plan/pointmaze.sh region blur # (blur only) a region goal, no goal image (pointmaze_region_blur.toml)
#   bash bench/plan/pointmaze.sh main blur   # the blurred-PCA encoder (pointmaze_train_blur.json,
#                                            # models under target/bench-plan/pointmaze_blur)
#   bash bench/plan/pointmaze.sh 50 blur2000 # the blurred-PCA encoder trained on the paper's
#                                            # 2000 x 100 episodes (pointmaze_50_blur2000.toml,
#                                            # models under target/bench-plan/pointmaze_blur2000);
#                                            # `wf blur2000` and `h10 blur2000` likewise
# The blur models are trained on one thread (--jobs 1: bit-identical on any machine).
# Every step is skipped when its output exists, so an interrupted run resumes.
# EPISODES (default 400) random-action trajectories of 100 steps (the paper: 2000 x 100).
set -euo pipefail
case "${2:-pca}" in
  blur) OUT=target/bench-plan/pointmaze_blur; CONFIG=bench/plan/pointmaze_train_blur.json; SUFFIX=_blur; JOBS=(--jobs 1) ;;
  blur2000) OUT=target/bench-plan/pointmaze_blur2000; CONFIG=bench/plan/pointmaze_train_blur.json; SUFFIX=_blur2000; JOBS=(--jobs 1); EPISODES=${EPISODES:-2000} ;;
  *) OUT=target/bench-plan/pointmaze; CONFIG=bench/plan/pointmaze_train.json; SUFFIX=; JOBS=() ;;
esac
SPEC=specs/navigation/pointmaze_umaze.bddl
EPISODES=${EPISODES:-400}
cargo build --release -p evwm-cli
EVWM=${CARGO_TARGET_DIR:-target}/release/evwm
mkdir -p "$OUT"
if [ ! -f "$OUT/data/dataset.json" ]; then
  "$EVWM" dataset "$SPEC" --policy random --goal random-state --episodes "$EPISODES" --steps 100 --images -o "$OUT/data"
fi
for s in 0 1 2; do
  if [ ! -f "$OUT/model_s$s.safetensors" ]; then
    "$EVWM" train "$SPEC" --data "$OUT/data" -o "$OUT/model_s$s.safetensors" --seed "$s" "${JOBS[@]}" --config "$CONFIG"
  fi
done
case "${1:-main}" in
  wf) "$EVWM" bench-plan "bench/plan/pointmaze_wf$SUFFIX.toml" -o "$OUT/table_wf" ;;
  50) "$EVWM" bench-plan "bench/plan/pointmaze_50$SUFFIX.toml" -o "$OUT/table_50" ;;
  h10|region) "$EVWM" bench-plan "bench/plan/pointmaze_$1$SUFFIX.toml" -o "$OUT/table_$1" ;;
  *) "$EVWM" bench-plan "bench/plan/pointmaze$SUFFIX.toml" -o "$OUT/table" ;;
esac

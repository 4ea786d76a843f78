#!/usr/bin/env bash
# The tabletop world-model report (issue 11; docs/LEARN.md "The tabletop"), from a clean checkout,
# in one command from the repository root:
#   bash bench/learn/tabletop.sh
# For each of the ten libero_goal specs: a training set of expert episodes with action noise and
# random-action bursts (`--perturb`, failures and recoveries), a held-out set of the same kind
# (other seeds), one model per goal (bench/learn/tabletop_train.json), and the held-out
# evaluation at H = 4 model steps (20 environment steps: the paper's H = 20 windows) as
# `evwm.model-eval/1` JSON; the contrast rates (the recorded window against Gaussian, zero and
# shuffled actions) on held-out demonstrations without bursts (seeds 300000..). Every step is skipped when its output exists, so an interrupted run
# resumes. EPISODES (default 250; 40 before 2026-12-24, docs/LEARN.md) training and HELD (default 10)
# held-out episodes per goal.
set -euo pipefail
OUT=${OUT:-target/bench-learn/tabletop}
EPISODES=${EPISODES:-250}
HELD=${HELD:-10}
PERTURB=${PERTURB:-0.02}
JOBS=${JOBS:-2}
cargo build --release -p evwm-cli
EVWM=${CARGO_TARGET_DIR:-target}/release/evwm
mkdir -p "$OUT"
for spec in specs/libero_goal/*.bddl; do
  name=$(basename "$spec" .bddl)
  d="$OUT/$name"
  mkdir -p "$d"
  if [ ! -f "$d/train/dataset.json" ]; then
    "$EVWM" dataset "$spec" --episodes "$EPISODES" --seed 0 --perturb "$PERTURB" --images --jobs "$JOBS" -o "$d/train"
  fi
  if [ ! -f "$d/held/dataset.json" ]; then
    "$EVWM" dataset "$spec" --episodes "$HELD" --seed 100000 --perturb "$PERTURB" --images --jobs "$JOBS" -o "$d/held"
  fi
  if [ ! -f "$d/model.safetensors" ]; then
    "$EVWM" train "$spec" --data "$d/train" -o "$d/model.safetensors" --seed 0 --jobs "$JOBS" --config bench/learn/tabletop_train.json
  fi
  if [ ! -f "$d/eval_h4.json" ]; then
    "$EVWM" eval-model "$d/model.safetensors" --data "$d/held" --horizon 4 --format json > "$d/eval_h4.tmp"
    mv "$d/eval_h4.tmp" "$d/eval_h4.json"
  fi
  # demonstrations without bursts (the expert with its noise only), for the contrast rates
  if [ ! -f "$d/demo/dataset.json" ]; then
    "$EVWM" dataset "$spec" --episodes "$HELD" --seed 300000 --images --jobs "$JOBS" -o "$d/demo"
  fi
  if [ ! -f "$d/contrast_h4.json" ]; then
    "$EVWM" eval-model "$d/model.safetensors" --data "$d/demo" --horizon 4 --contrast 1000 --format json > "$d/contrast_h4.tmp"
    mv "$d/contrast_h4.tmp" "$d/contrast_h4.json"
  fi
done
# the table (docs/LEARN.md): one row per goal, from the eval JSON
{
  echo "| goal | windows (positive) | success AUC, heads | goal false at start | encoded true future | verifier S | ranked | S gap | ranked gap | demo > Gaussian / zero / shuffled (S) | (ranked) |"
  echo "|---|---|---|---|---|---|---|---|---|---|---|"
  for f in "$OUT"/*/eval_h4.json; do
    jq -r --arg g "$(basename "$(dirname "$f")")" --slurpfile k "$(dirname "$f")/contrast_h4.json" '
      .contrast = $k[0].contrast |
      def r: if . == null then "—" else (. * 1000 | round / 1000 | tostring) end;
      def c(s): if .contrast == null or .contrast[s] == null then "—" else
        "\(.contrast[s].gaussian.demo_higher | r) / \(.contrast[s].zero.demo_higher | r) / \(.contrast[s].shuffled.demo_higher | r)" end;
      "| \($g) | \(.channels.success.windows) (\(.channels.success.positives)) | \(.channels.success.auc | r) | \(.success_goal_false_at_start.auc | r) | \(.success_on_encoded_future.auc | r) | \(.verifier_score.success_auc | r) | \(.ranked.success_auc | r) | \(.verifier_score.gap | r) | \(.ranked.gap | r) | \(c("verifier_score")) | \(c("ranked")) |"' "$f"
  done
} | tee "$OUT/table.md"

#!/usr/bin/env bash
# The tabletop Goal10 table (the EV-WM paper's LIBERO-goal H = 20 windows), in one command
# from the repository root, after bench/learn/tabletop.sh has trained one model per goal:
#   bash bench/learn/tabletop.sh && bash bench/plan/tabletop_goal10.sh
# For each of the ten libero_goal specs, 10 windows (seeds 1000000 + 99·n + 1, outside the
# models' training seeds 0..249): each starts 20 environment steps before the noisy scripted
# expert first meets the goal on that seed, and one 4-step plan (20 environment steps at
# frameskip 5) is executed; success is the compiled goal at the window's end. Rows:
# demonstration replay (the expert's window from the start, recorded with its action noise),
# direct CEM replacement (EV-WM's S on the predicted events, w_f = 0: no goal image) and the
# conservative hybrid gate fitted on 20 training windows per goal (seeds 0..19, the models'
# training seeds; `gate_fit`). Each goal's table is resumable (evwm bench-plan); the summary
# of the ten is DIR/summary.md.
set -euo pipefail
MODELS=${MODELS:-target/bench-learn/tabletop}
OUT=${OUT:-target/bench-plan/tabletop_goal10}
cargo build --release -p evwm-cli
EVWM=${CARGO_TARGET_DIR:-target}/release/evwm
mkdir -p "$OUT"
for spec in specs/libero_goal/*.bddl; do
  name=$(basename "$spec" .bddl)
  model="$MODELS/$name/model.safetensors"
  [ -f "$model" ] || { echo "no model $model: run bench/learn/tabletop.sh first" >&2; exit 2; }
  mkdir -p "$OUT/$name"
  sed -e "s|@SPEC@|$spec|" -e "s|@MODEL@|$model|" -e "s|@NAME@|$name|" bench/plan/tabletop_goal10.toml.in > "$OUT/$name/bench.toml"
  "$EVWM" bench-plan "$OUT/$name/bench.toml" -o "$OUT/$name/table"
done
# the ten goals pooled: successes of 100 per row
{
  echo "| row | successes of $(( $(ls -d "$OUT"/*/table | wc -l) * 10 )) | per goal |"
  echo "|---|---|---|"
  for r in 0 1 2; do
    jq -rs --argjson r "$r" '
      [.[] | .rows[$r]] as $x
      | "| \($x[0].row) | \([$x[].success] | add) | \([$x[].success | tostring] | join(" / ")) |"' \
      "$OUT"/*/table/results.json
  done
} | tee "$OUT/summary.md"

#!/usr/bin/env bash
# One `evwm run` per goal spec on one core: the planning time `--explain-plan` prints (seed 0),
# then the whole process's wall and user time (reset, plan, the plan's episode, the MCAP written
# and checked). docs/SIM.md's "One episode on one core" table is this script's output.
#
#   bash docs/bench/episodes_one_core.sh [EVWM]      (default target/release/evwm)
set -uo pipefail
cd "$(dirname "$0")/../.."
evwm=${1:-target/release/evwm}
t=$(mktemp -d)
trap 'rm -rf "$t"' EXIT
echo "# $(date -u +%FT%TZ) $(nproc) cores; load: $(cut -d' ' -f1-3 /proc/loadavg)"
for s in specs/libero_goal/*.bddl specs/goals/*.bddl; do
  plan=$(taskset -c 0 "$evwm" run "$s" --explain-plan -o "$t/p.mcap" 2>&1 | grep -o 'planned in [0-9.]* s' | head -1)
  /usr/bin/time -o "$t/time" -f "%e %U" taskset -c 0 "$evwm" run "$s" -q -o "$t/e.mcap" >/dev/null 2>&1
  echo "$s | $plan | wall user: $(tr '\n' ' ' < "$t/time")"
done
echo "# load after: $(cut -d' ' -f1-3 /proc/loadavg)"

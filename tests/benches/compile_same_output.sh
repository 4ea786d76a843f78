#!/usr/bin/env bash
# Two builds of `evwm` print the same thing: every `--format` of `evwm compile` (summary, json,
# dot, none, and program under both profiles), stdout and stderr and the exit status, compared
# byte for byte over BEHAVIOR's and LIBERO's task sets (when EVWM_BEHAVIOR_BDDL and
# EVWM_LIBERO_BDDL name them, as .ci/run sets them), the shared corpus, tests/data, specs and
# examples. For changes meant to be invisible (a faster path), beside the goldens.
#
#   bash tests/benches/compile_same_output.sh OLD_EVWM NEW_EVWM
set -uo pipefail
cd "$(dirname "$0")/../.."
old=$1 new=$2
out="$(mktemp -d)"
sets=(../shared/corpus tests/data specs examples)
[ -n "${EVWM_BEHAVIOR_BDDL:-}" ] && sets+=("$EVWM_BEHAVIOR_BDDL")
[ -n "${EVWM_LIBERO_BDDL:-}" ] && sets+=("$EVWM_LIBERO_BDDL")
fail=0
for f in summary json dot program none; do
  for prof in libero strict; do
    [ "$f" != program ] && [ "$prof" = strict ] && continue
    for i in "${!sets[@]}"; do
      for side in old new; do
        "${!side}" compile --color never --format "$f" --profile "$prof" --jobs 1 "${sets[$i]}" \
          >"$out/$side.out" 2>"$out/$side.err"
        echo "exit $?" >>"$out/$side.err"
      done
      for s in out err; do
        if ! cmp -s "$out/old.$s" "$out/new.$s"; then
          echo "DIFFERENT: --format $f --profile $prof ${sets[$i]} (std$s)"
          fail=1
        fi
      done
      echo "same: --format $f --profile $prof ${sets[$i]}: $(wc -c <"$out/new.out") + $(wc -c <"$out/new.err") bytes"
    done
  done
done
rm -rf "$out"
exit $fail

#!/usr/bin/env bash
# `evwm compile` against BEHAVIOR's Python `bddl` 3.6.0 on bddl's own 1,016 activities, measured
# the way docs/PERFORMANCE.md's protocol asks: one sitting, runs alternating, each whole process
# pinned to one core (`taskset -c 0`), the optimised distribution CPython (`/usr/bin/python3`,
# Debian's python3 package) and, for reference, the default `python3`; min/median/max and the
# machine's load are printed, and the ratio of medians is what is claimed.
#
#   bash tests/benches/compile_vs_bddl.sh [ROUNDS]      (default 5 rounds)
#
# Whole process: `evwm compile --format none FILES` against `python bddl_compile.py FILES`
# (interpreter start, imports, reading, parse_problem + compile_state(goal) for every file).
# A floor beside them: `cat FILES >/dev/null`, a process that only opens and reads the files.
# In-process: the criterion bench `behavior_full` (compile_files, and read_files as the floor),
# pinned to core 0, against `bddl_compile.py --reps N` on both Pythons, alternating too.
# Set IN_PROCESS=0 to skip that part. To compare two builds of evwm in the same sitting, set
# EVWM_BASE_BIN (another `evwm` binary) and, for the in-process part, EVWM_BASE_BENCH (another
# build's compile bench executable): each runs in every round beside the current one.
# Set IN_PROCESS=0 to skip that part. Network is used only to fetch the bddl sdist and `future`
# (bddl imports it) into ~/.cache/evwm/peers the first time.
set -euo pipefail
cd "$(dirname "$0")/../.."
rounds="${1:-5}"
cache="${EVWM_PEERS:-$HOME/.cache/evwm/peers}"
mkdir -p "$cache"

# The peer: bddl 3.6.0's sdist (its activity_definitions are the 1,016 activities).
if [ ! -d "$cache/bddl-3.6.0/bddl" ]; then
  python3 -m pip download --quiet --no-deps --disable-pip-version-check -d "$cache" bddl==3.6.0
  tar -xzf "$cache/bddl-3.6.0.tar.gz" -C "$cache"
fi
if [ ! -d "$cache/pylib/future" ]; then
  python3 -m pip install --quiet --disable-pip-version-check --target "$cache/pylib" future
fi
if [ ! -x /usr/bin/python3 ]; then
  apt-get update -qq && apt-get install -y -qq python3 >/dev/null
fi
if ! /usr/bin/python3 -c "import numpy" 2>/dev/null; then  # bddl.condition_evaluation imports it
  apt-get update -qq && apt-get install -y -qq python3-numpy >/dev/null
fi
acts="${EVWM_BEHAVIOR_BDDL:-$cache/bddl-3.6.0/bddl/activity_definitions}"
mapfile -t files < <(ls "$acts"/*/problem0.bddl)
[ "${#files[@]}" -eq 1016 ] || { echo "expected 1016 activities in $acts, found ${#files[@]}" >&2; exit 2; }
export PYTHONPATH="$cache/bddl-3.6.0:$cache/pylib"
peer="tests/benches/bddl_compile.py"
target="${CARGO_TARGET_DIR:-target}"
evwm="${EVWM_BIN:-$target/release/evwm}"
[ -x "$evwm" ] || cargo build --release -p evwm-cli
# The default python3 may be a shim (pyenv): time the interpreter it runs, not the shim.
defpy="$(python3 -c 'import sys; print(sys.executable)')"

run1() { # one run: "WALL CPU" in milliseconds (CPU = user + system, of the process and children)
  local TIMEFORMAT='%3R %3U %3S' out
  out=$({ time "$@" >/dev/null 2>&1; } 2>&1) || { echo "failed: $*" >&2; exit 1; }
  echo "$out" | awk '{printf "%.0f %.0f\n", $1 * 1000, ($2 + $3) * 1000}'
}
stats() { # min median max of the numbers given
  printf '%s\n' "$@" | sort -g | awk '{a[NR]=$1} END {printf "%.1f / %.1f / %.1f", a[1], (NR%2 ? a[(NR+1)/2] : (a[NR/2]+a[NR/2+1])/2), a[NR]}'
}
median() { printf '%s\n' "$@" | sort -g | awk '{a[NR]=$1} END {print (NR%2 ? a[(NR+1)/2] : (a[NR/2]+a[NR/2+1])/2)}'; }

echo "machine: $(nproc) cores, $(grep -m1 'model name' /proc/cpuinfo | cut -d: -f2- | sed 's/^ //')"
echo "evwm: $evwm ($("$evwm" --version))"
echo "optimised python: /usr/bin/python3 ($(/usr/bin/python3 --version 2>&1)); default: $defpy ($("$defpy" --version 2>&1))"
echo "files: ${#files[@]} activities from $acts"
echo "load before: $(cut -d' ' -f1-3 /proc/loadavg)"
# Warm the page cache and check that both sides accept every file.
"$evwm" compile --format none "${files[@]}" >/dev/null 2>&1
/usr/bin/python3 "$peer" "${files[@]}" >/dev/null 2>&1

base="${EVWM_BASE_BIN:-}"
[ -z "$base" ] || echo "base evwm: $base ($("$base" --version))"
declare -a E P D C Ec Pc Dc Cc B Bc
for ((r = 0; r < rounds; r++)); do
  read -r w c < <(run1 taskset -c 0 "$evwm" compile --format none "${files[@]}"); E+=("$w"); Ec+=("$c")
  if [ -n "$base" ]; then
    read -r w c < <(run1 taskset -c 0 "$base" compile --format none "${files[@]}"); B+=("$w"); Bc+=("$c")
  fi
  read -r w c < <(run1 taskset -c 0 /usr/bin/python3 "$peer" "${files[@]}"); P+=("$w"); Pc+=("$c")
  read -r w c < <(run1 taskset -c 0 "$defpy" "$peer" "${files[@]}"); D+=("$w"); Dc+=("$c")
  read -r w c < <(run1 taskset -c 0 cat "${files[@]}"); C+=("$w"); Cc+=("$c")
done
ratio() { echo "scale=1; $(median "${@:2}") / $1" | bc; }
echo
echo "whole process, one core, ${#files[@]} files once, $rounds alternating rounds, ms (min / median / max):"
printf '  %-36s %-26s %s\n' "" "wall" "CPU (user + sys)"
printf '  %-36s %-26s %s\n' "evwm compile --format none" "$(stats "${E[@]}")" "$(stats "${Ec[@]}")"
[ -z "$base" ] || printf '  %-36s %-26s %s\n' "base: EVWM_BASE_BIN" "$(stats "${B[@]}")" "$(stats "${Bc[@]}")"
printf '  %-36s %-26s %s\n' "bddl on /usr/bin/python3" "$(stats "${P[@]}")" "$(stats "${Pc[@]}")"
printf '  %-36s %-26s %s\n' "bddl on $defpy" "$(stats "${D[@]}")" "$(stats "${Dc[@]}")"
printf '  %-36s %-26s %s\n' "floor: cat FILES >/dev/null" "$(stats "${C[@]}")" "$(stats "${Cc[@]}")"
em=$(median "${E[@]}")
emc=$(median "${Ec[@]}")
echo "  ratio of medians, wall: $(ratio "$em" "${P[@]}")x the optimised CPython, $(ratio "$em" "${D[@]}")x the default one"
echo "  ratio of medians, CPU:  $(ratio "$emc" "${Pc[@]}")x the optimised CPython, $(ratio "$emc" "${Dc[@]}")x the default one"
if [ -n "$base" ]; then
  echo "  base / current, ratio of medians: wall $(echo "scale=2; $(median "${B[@]}") / $em" | bc)x," \
    "CPU $(echo "scale=2; $(median "${Bc[@]}") / $emc" | bc)x"
fi
echo "  evwm's median wall time is $(echo "scale=1; $em / $(median "${C[@]}")" | bc)x the floor's"
echo "load after: $(cut -d' ' -f1-3 /proc/loadavg)"

if [ "${IN_PROCESS:-1}" = 1 ]; then
  bench=$(cargo bench -p evwm-tests --bench compile --no-run --message-format=json 2>/dev/null |
    grep -o '"executable":"[^"]*"' | cut -d'"' -f4 | tail -1)
  [ -x "$bench" ] || { echo "could not build the compile bench" >&2; exit 1; }
  thrpt() { # the median throughput criterion prints for one bench id, in files/s
    EVWM_BEHAVIOR_BDDL="$acts" taskset -c 0 "${BENCH:-$bench}" --bench --warm-up-time 1 \
      --measurement-time 3 --noplot "^behavior_full/$1\$" 2>/dev/null |
      awk '/thrpt:/ {v=$4; u=$5; gsub(/\[/,"",v); m=(u ~ /^K/ ? 1e3 : (u ~ /^M/ ? 1e6 : 1)); printf "%.0f\n", v*m; exit}'
  }
  bbench="${EVWM_BASE_BENCH:-}"
  declare -a IE IC IF IP ID BE BC
  for ((r = 0; r < rounds; r++)); do
    IE+=("$(thrpt compile_files)")
    IC+=("$(thrpt check_files)")
    if [ -n "$bbench" ]; then
      BE+=("$(BENCH="$bbench" thrpt compile_files)")
      BC+=("$(BENCH="$bbench" thrpt check_files)")
    fi
    # bddl prints a line of its own on stdout (it meets the stray `\` of one activity).
    IP+=("$(taskset -c 0 /usr/bin/python3 "$peer" --reps 3 "${files[@]}" 2>/dev/null | tail -1 | cut -d' ' -f1)")
    ID+=("$(taskset -c 0 "$defpy" "$peer" --reps 3 "${files[@]}" 2>/dev/null | tail -1 | cut -d' ' -f1)")
    IF+=("$(thrpt read_files)")
  done
  echo
  echo "in-process, one core, files/s (min / median / max over $rounds alternating rounds);"
  echo "evwm builds the whole graph here (compile, not check), as bddl builds its goal:"
  echo "  evwm_compiler::compile (criterion behavior_full/compile_files)  $(stats "${IE[@]}")"
  echo "  evwm_compiler::check (behavior_full/check_files; --format none) $(stats "${IC[@]}")"
  if [ -n "$bbench" ]; then
    echo "  base (EVWM_BASE_BENCH): compile_files                           $(stats "${BE[@]}")"
    echo "  base (EVWM_BASE_BENCH): check_files                             $(stats "${BC[@]}")"
  fi
  echo "  bddl parse_problem + compile_state(goal), /usr/bin/python3     $(stats "${IP[@]}")"
  echo "  the same on $defpy                            $(stats "${ID[@]}")"
  echo "  floor: open + read every file (behavior_full/read_files)       $(stats "${IF[@]}")"
  iem=$(median "${IE[@]}")
  echo "  ratio of medians, compile: $(echo "scale=1; $iem / $(median "${IP[@]}")" | bc)x the optimised CPython," \
    "$(echo "scale=1; $iem / $(median "${ID[@]}")" | bc)x the default one"
  echo "  ratio of medians, check:   $(echo "scale=1; $(median "${IC[@]}") / $(median "${IP[@]}")" | bc)x the optimised CPython," \
    "$(echo "scale=1; $(median "${IC[@]}") / $(median "${ID[@]}")" | bc)x the default one"
  if [ -n "$bbench" ]; then
    echo "  current / base, ratio of medians: compile $(echo "scale=2; $iem / $(median "${BE[@]}")" | bc)x," \
      "check $(echo "scale=2; $(median "${IC[@]}") / $(median "${BC[@]}")" | bc)x"
  fi
  echo "load after: $(cut -d' ' -f1-3 /proc/loadavg)"
fi

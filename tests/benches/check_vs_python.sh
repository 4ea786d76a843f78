#!/usr/bin/env bash
# `evwm check` against the Python peer, under docs/PERFORMANCE.md's protocol: one sitting,
# alternating runs, min/median/max of each, the machine's load beside them, the ratio claimed.
#
#   tests/benches/check_vs_python.sh [LOG.mcap] [RUNS]
#
# LOG defaults to the check bench's 1 M-frame file (`target/tmp/evwm-check-bench-1000000.mcap`,
# written by `EVWM_BENCH_FRAMES=1000000 cargo bench -p evwm-tests --bench check`); RUNS to 5.
# Each round runs, in this order: `evwm check -q` with the default jobs (two on two CPUs),
# `evwm check -q --jobs 1`, and `tests/benches/python_read.py` (the `mcap` package and
# `json.loads` of every message) on `/usr/bin/python3` (Debian's optimised CPython 3.11) and,
# for reference, on `python3` from PATH when that is another interpreter. Python needs the `mcap`
# package: the script uses the venv in $PYVENV (default /tmp/pyck), made from /usr/bin/python3
# with `pip install mcap` when missing. EVWM (default: target/release/evwm, or
# $CARGO_TARGET_DIR/release/evwm) is the binary timed; EVWM_BASE, if set, a second binary (an
# older build) timed the same way in each round (`base-2`, `base-1`), for before/after.
# BINLOG, if set, the same frames in the binary frame encoding (the check bench's
# `evwm-check-bench-N.bin.mcap`, `EVWM_BENCH_FORMATS=bin`): `evwm check` on it is timed in each
# round too (`bin-2`, `bin-1`) and compared with Python reading the JSON log (there is no Python
# reader of the binary encoding; the content is the same).
set -euo pipefail
cd "$(dirname "$0")/../.."
LOG=${1:-target/tmp/evwm-check-bench-1000000.mcap}
RUNS=${2:-5}
SPEC=../shared/corpus/libero/libero_goal/open_the_top_drawer_and_put_the_bowl_inside.bddl
EVWM=${EVWM:-${CARGO_TARGET_DIR:-target}/release/evwm}
PYVENV=${PYVENV:-/tmp/pyck}
[ -x "$EVWM" ] || { echo "no $EVWM: cargo build --release -p evwm-cli" >&2; exit 1; }
[ -f "$LOG" ] || { echo "no $LOG: EVWM_BENCH_FRAMES=1000000 cargo bench -p evwm-tests --bench check" >&2; exit 1; }
if [ ! -x "$PYVENV/bin/python" ]; then
    /usr/bin/python3 -m venv "$PYVENV"
    "$PYVENV/bin/pip" install -q mcap
fi
# The venv's python is /usr/bin/python3 itself (a venv links the interpreter it was made from).
PYS=("$PYVENV/bin/python")
# PYREF: another interpreter with `mcap` installed (e.g. a venv of the machine's default,
# non-PGO python3) to time as a reference; else python3 from PATH if it differs and has mcap.
OTHER=${PYREF:-$(command -v python3 || true)}
if [ -n "$OTHER" ] && [ "$(readlink -f "$OTHER")" != "$(readlink -f /usr/bin/python3)" ] \
    && "$OTHER" -c 'import mcap' 2>/dev/null; then
    PYS+=("$OTHER")
fi
FRAMES=$("$EVWM" check --jobs 1 "$SPEC" "$LOG" 2>/dev/null | grep -o '[0-9]* frames' | head -1 | grep -o '[0-9]*' || true)
FRAMES=${FRAMES:-1000000}
echo "# $(date -u +%FT%TZ) $(uname -n) $(nproc) CPUs, $(grep -m1 'model name' /proc/cpuinfo | cut -d: -f2 | xargs)"
echo "# evwm: $EVWM ($(git rev-parse --short HEAD 2>/dev/null || echo '?')); log: $LOG ($FRAMES frames); runs: $RUNS"
for p in "${PYS[@]}"; do echo "# python: $p = $("$p" -c 'import sys; print(sys.version.split()[0], sys.executable)')"; done
tmp=$(mktemp -d)
trap 'rm -rf "$tmp"' EXIT
secs() { # label, command...: one timed run, its wall seconds appended to $tmp/label
    local label=$1; shift
    local t0 t1
    local rc=0
    t0=$(date +%s.%N)
    "$@" >/dev/null 2>"$tmp/err" || rc=$?
    t1=$(date +%s.%N)
    # `evwm check` exits 1 when a log does not satisfy the spec (this one does not); more is
    # a failure.
    if [ "$rc" -gt 1 ]; then
        echo "$label failed ($rc): $(tail -3 "$tmp/err")" >&2
        exit 1
    fi
    echo "$t1 - $t0" | bc -l >>"$tmp/$label"
}
for r in $(seq 1 "$RUNS"); do
    echo "round $r: load $(cut -d' ' -f1-3 /proc/loadavg)"
    secs evwm-2 "$EVWM" check -q "$SPEC" "$LOG"
    secs evwm-1 "$EVWM" check -q --jobs 1 "$SPEC" "$LOG"
    if [ -n "${BINLOG:-}" ]; then
        secs bin-2 "$EVWM" check -q "$SPEC" "$BINLOG"
        secs bin-1 "$EVWM" check -q --jobs 1 "$SPEC" "$BINLOG"
    fi
    if [ -n "${EVWM_BASE:-}" ]; then
        secs base-2 "$EVWM_BASE" check -q "$SPEC" "$LOG"
        secs base-1 "$EVWM_BASE" check -q --jobs 1 "$SPEC" "$LOG"
    fi
    i=0
    for p in "${PYS[@]}"; do
        secs "python-$i" "$p" tests/benches/python_read.py "$LOG"
        i=$((i + 1))
    done
done
echo "load after: $(cut -d' ' -f1-3 /proc/loadavg)"
stats() { # file: min median max (seconds)
    sort -g "$1" | awk '{a[NR]=$1} END {m=(NR%2)?a[(NR+1)/2]:(a[NR/2]+a[NR/2+1])/2; printf "%.2f %.2f %.2f", a[1], m, a[NR]}'
}
printf '%-10s %8s %8s %8s %12s\n' run min_s med_s max_s med_frames/s
declare -A MED
for f in evwm-2 evwm-1 $(cd "$tmp" && ls bin-* base-* python-* 2>/dev/null); do
    read -r mn md mx <<<"$(stats "$tmp/$f")"
    MED[$f]=$md
    printf '%-10s %8s %8s %8s %12.0f\n' "$f" "$mn" "$md" "$mx" "$(echo "$FRAMES / $md" | bc -l)"
done
i=0
for p in "${PYS[@]}"; do
    py=${MED[python-$i]}
    [ -n "${BINLOG:-}" ] && echo "vs $p (median/median): binary log, evwm 2 jobs $(echo "$py / ${MED[bin-2]}" | bc -l | xargs printf '%.1f')x, --jobs 1 $(echo "$py / ${MED[bin-1]}" | bc -l | xargs printf '%.1f')x"
    [ -n "${EVWM_BASE:-}" ] && echo "vs $p (median/median): base 2 jobs $(echo "$py / ${MED[base-2]}" | bc -l | xargs printf '%.1f')x, --jobs 1 $(echo "$py / ${MED[base-1]}" | bc -l | xargs printf '%.1f')x"
    echo "vs $p (median/median): evwm 2 jobs $(echo "$py / ${MED[evwm-2]}" | bc -l | xargs printf '%.1f')x, --jobs 1 $(echo "$py / ${MED[evwm-1]}" | bc -l | xargs printf '%.1f')x"
    i=$((i + 1))
done

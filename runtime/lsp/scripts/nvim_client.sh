#!/bin/sh
# Neovim headless with its built-in LSP client against the server (Debian: apt-get install
# neovim). Usage: runtime/lsp/scripts/nvim_client.sh [FILE.bddl] (default: a LIBERO spec).
# Builds the stdio example binary; set EVWM_LSP to use another (e.g. the `evwm lsp` wrapper).
set -eu
here=$(cd "$(dirname "$0")" && pwd)
repo=$(cd "$here/../../.." && pwd)
file=${1:-$repo/specs/libero_goal/open_the_top_drawer_and_put_the_bowl_inside.bddl}
target=${CARGO_TARGET_DIR:-$repo/target}
if [ -z "${EVWM_LSP:-}" ]; then
  (cd "$repo" && cargo build -q --release -p evwm-lsp --example evwm-lsp)
  EVWM_LSP=$target/release/examples/evwm-lsp
fi
tmp=$(mktemp -d)
trap 'rm -rf "$tmp"' EXIT
cp "$file" "$tmp/task.bddl"
cd "$tmp"
EVWM_LSP=$EVWM_LSP EVWM_FILE=$tmp/task.bddl HOME=$tmp XDG_CACHE_HOME=$tmp/cache \
  nvim --headless -u NONE -i NONE -n -c "luafile $here/nvim_client.lua"

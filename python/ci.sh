#!/usr/bin/env bash
# CI for the Python package: a fresh virtual environment under a temporary directory,
# `pip install ./python` (maturin builds the extension from the clone, fetching only
# from the package registries), the test requirements, pytest.
#
# Usage: bash python/ci.sh   (from anywhere; needs python3 >= 3.9 with venv, and cargo)
# Environment:
#   PYTHON    interpreter to make the venv with (default python3)
#   TWR_BIN   the twr binary the CLI comparisons run; default: the newest already built
#             in the workspace's target directory, else `cargo build -p twr-cli` builds it.
#   KEEP_VENV=1 keeps the venv (its path is printed).
set -euo pipefail
here="$(cd "$(dirname "$0")" && pwd)"
root="$(dirname "$here")"
python="${PYTHON:-python3}"
start=$(date +%s)

tmp="$(mktemp -d "${TMPDIR:-/tmp}/twr-python-ci.XXXXXX")"
cleanup() { if [ "${KEEP_VENV:-0}" != 1 ]; then rm -rf "$tmp"; else echo "venv kept: $tmp/venv"; fi; }
trap cleanup EXIT

"$python" -m venv "$tmp/venv"
venv_py="$tmp/venv/bin/python"
"$venv_py" -m pip install --quiet --upgrade pip

echo "== pip install ./python"
t0=$(date +%s)
(cd "$root" && "$venv_py" -m pip install --quiet ./python)
t1=$(date +%s)
echo "   built and installed in $((t1 - t0)) s"

echo "== test requirements"
"$venv_py" -m pip install --quiet pytest scipy rainflow pyuff==2.5.8

if [ -z "${TWR_BIN:-}" ]; then
  # tests/conftest.py takes the newest of target/{release,debug}/twr; build one if
  # there is none.
  tdir="${CARGO_TARGET_DIR:-$root/target}"
  if [ ! -x "$tdir/release/twr" ] && [ ! -x "$tdir/debug/twr" ]; then
    echo "== cargo build -p twr-cli (for the CLI comparisons)"
    (cd "$root" && cargo build --quiet -p twr-cli)
  fi
fi
echo "== pytest"
# Run from the tests folder, so `import twr` finds the installed package, not the
# source tree (which has no compiled extension).
cd "$here/tests"
"$venv_py" -m pytest -q -p no:cacheprovider .
echo "python CI done in $(( $(date +%s) - start )) s"

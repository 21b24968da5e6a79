#!/usr/bin/env bash
# Long records in flat memory (issue 14): wall time and peak RSS of `twr frf`, `twr psd`,
# `twr info` and `twr convert` on RPC III float files made by bench_stream_data.py, and
# the --threads check (the FRF JSON must be byte-identical for 1 and 2 threads).
#
# Usage: scripts/bench_stream.sh [--long] [--baseline OLD_TWR]
#   --long               also the 8 h x 48 channel case (12 drives + 36 responses,
#                        5.7 GB in /tmp; about 1 min to generate)
#   --baseline OLD_TWR   also time `twr frf` of another build (e.g. the in-memory one of
#                        main) on the 1 h case
# Files go to $TWR_BENCH_DIR (default /tmp/twr-bench-stream) and are reused; nothing is
# written in the repository. Peak RSS and wall time come from /usr/bin/time -v.
set -euo pipefail
cd "$(dirname "$0")/.."
LONG=0
BASELINE=""
while [ $# -gt 0 ]; do
  case "$1" in
    --long) LONG=1 ;;
    --baseline) BASELINE="$2"; shift ;;
    *) echo "unknown argument $1" >&2; exit 2 ;;
  esac
  shift
done
DIR="${TWR_BENCH_DIR:-/tmp/twr-bench-stream}"
mkdir -p "$DIR"
cargo build --release -p twr-cli --quiet
TWR="${CARGO_TARGET_DIR:-target}/release/twr"

make_case() { # seconds drives responses
  local d="$DIR/drive_$1s_$2.drv" r="$DIR/response_$1s_$3.rsp"
  if [ ! -f "$d" ] || [ ! -f "$r" ]; then
    python3 scripts/bench_stream_data.py --seconds "$1" --drives "$2" --responses "$3" --out-dir "$DIR" >/dev/null
  fi
}

# measure LABEL CMD...: one line "LABEL  wall s  peak MB"
measure() {
  local label="$1"; shift
  local log="$DIR/time.log"
  /usr/bin/time -v "$@" >"$DIR/out.log" 2>"$log" || { cat "$log" >&2; exit 1; }
  local wall rss
  wall=$(awk -F': ' '/Elapsed \(wall clock\)/ {print $2}' "$log" |
    awk -F: '{ if (NF == 3) print $1 * 3600 + $2 * 60 + $3; else print $1 * 60 + $2 }')
  rss=$(awk -F': ' '/Maximum resident set size/ {printf "%.0f", $2 / 1024}' "$log")
  printf '%-52s %8.2f s %8s MB\n' "$label" "$wall" "$rss"
}

run_case() { # seconds drives responses label
  make_case "$1" "$2" "$3"
  local d="$DIR/drive_$1s_$2.drv" r="$DIR/response_$1s_$3.rsp" l="$4"
  local mb
  mb=$(( ($(stat -c %s "$d") + $(stat -c %s "$r")) / 1000000 ))
  echo "== $l: $2 drives + $3 responses, $1 s at 1024 Hz, RPC III float, $mb MB on disk"
  measure "twr frf (H1, block 2048)" "$TWR" frf --drive "$d" --response "$r" --out "$DIR/frf.json" --force
  measure "twr frf --threads 1" "$TWR" --threads 1 frf --drive "$d" --response "$r" --out "$DIR/frf1.json" --force
  if cmp -s "$DIR/frf.json" "$DIR/frf1.json"; then echo "   FRF JSON identical for all cores and 1 thread"; else echo "   FRF JSON DIFFERS between thread counts" >&2; exit 1; fi
  measure "twr psd (18/36 channels)" "$TWR" psd "$r" --out "$DIR/psd.json" --force
  measure "twr info" "$TWR" info "$r"
  measure "twr convert float -> short (two passes)" "$TWR" convert "$r" "$DIR/short.rsp" --force
  if [ "$1" -le 3600 ]; then
    measure "twr convert drive -> CSV" "$TWR" convert "$d" "$DIR/drive.csv" --force
    measure "twr convert CSV -> RPC III float" "$TWR" convert "$DIR/drive.csv" "$DIR/back.drv" --data-type float --force
    rm -f "$DIR/drive.csv" "$DIR/back.drv"
  fi
  rm -f "$DIR/short.rsp"
}

run_case 3600 6 18 "1 h x 24 channels"
if [ -n "$BASELINE" ]; then
  measure "baseline: $BASELINE frf" "$BASELINE" frf --drive "$DIR/drive_3600s_6.drv" --response "$DIR/response_3600s_18.rsp" --out "$DIR/frf_base.json" --force
fi
if [ "$LONG" = 1 ]; then
  run_case 28800 12 36 "8 h x 48 channels"
fi

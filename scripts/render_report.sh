#!/usr/bin/env bash
# Renders an HTML report (e.g. from `twr report DIR`) to a PNG screenshot with
# headless Chromium (Debian's `chromium` package), so anyone can look at a report.
#
#   scripts/render_report.sh REPORT.html [OUT.png] [WIDTHxHEIGHT]
#
# Defaults: OUT = REPORT.png beside the report, 1400x5000. Installs chromium with apt
# if it is missing and we are root. No network is used by the page (the report is
# self-contained); background networking is disabled.
set -euo pipefail

if [[ $# -lt 1 || $1 == -h || $1 == --help ]]; then
    sed -n '2,9p' "$0" | sed 's/^# \{0,1\}//'
    exit 2
fi
html=$1
out=${2:-${html%.*}.png}
size=${3:-1400x5000}
[[ -f $html ]] || { echo "error: $html: no such file" >&2; exit 1; }
[[ $size =~ ^[0-9]+x[0-9]+$ ]] || { echo "error: size '$size' must be WIDTHxHEIGHT, e.g. 1400x5000" >&2; exit 1; }

browser=$(command -v chromium || command -v chromium-browser || true)
if [[ -z $browser ]]; then
    if [[ $(id -u) -eq 0 ]] && command -v apt-get >/dev/null; then
        echo "installing chromium (apt-get)..." >&2
        apt-get update -qq >/dev/null
        DEBIAN_FRONTEND=noninteractive apt-get install -y -qq chromium >/dev/null
        browser=$(command -v chromium)
    else
        echo "error: chromium is not installed (Debian: apt-get install chromium)" >&2
        exit 1
    fi
fi

abs=$(cd "$(dirname "$html")" && pwd)/$(basename "$html")
out_abs=$(cd "$(dirname "$out")" && pwd)/$(basename "$out")
profile=$(mktemp -d)
trap 'rm -rf "$profile"' EXIT
"$browser" --headless --no-sandbox --disable-gpu --disable-background-networking \
    --disable-component-update --disable-sync --no-first-run --hide-scrollbars \
    --user-data-dir="$profile" --window-size="${size/x/,}" \
    --screenshot="$out_abs" "file://$abs" >/dev/null 2>"$profile/chromium.log" || {
    echo "error: chromium failed; its log:" >&2
    cat "$profile/chromium.log" >&2
    exit 1
}
[[ -s $out_abs ]] || { echo "error: chromium wrote no $out_abs" >&2; exit 1; }
echo "$out_abs"

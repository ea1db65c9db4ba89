#!/usr/bin/env bash
# Render a report in headless Chromium and save a full-page screenshot:
#   bash validation/screenshot-report.sh out/report/index.html out/report/screenshot.png
# Needs Debian's chromium (apt-get install chromium).
set -euo pipefail
html=$(realpath "$1")
png=${2:-$(dirname "$html")/screenshot.png}
chromium --headless --no-sandbox --disable-gpu --disable-quic --no-first-run \
  --disable-background-networking --disable-component-update --disable-sync \
  --user-data-dir="$(mktemp -d)" --hide-scrollbars --window-size=1200,7000 \
  --screenshot="$png" "file://$html" 2>/dev/null
echo "$png"

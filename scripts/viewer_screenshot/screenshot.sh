#!/usr/bin/env bash
# Screenshot of docs/foxglove_layout.json over a recorded bag, in a Lichtblick web build.
#
#   scripts/viewer_screenshot/screenshot.sh LICHTBLICK_WEB_DIR BAG.mcap OUT.png [TIME] [WAIT_S]
#
# LICHTBLICK_WEB_DIR: the web build (web/.webpack of a Lichtblick checkout, made by
# build_lichtblick.sh). TIME: where to seek, RFC 3339 (the sim's clock starts at the
# epoch: 1970-01-01T00:00:05Z is 5 s into the run). Needs node, npm and chromium.
set -euo pipefail
here=$(cd "$(dirname "$0")" && pwd)
root=$(cd "$here/../.." && pwd)
app=$(cd "$1" && pwd)
bag=$(cd "$(dirname "$2")" && pwd)/$(basename "$2")
out=$3
time=${4:-}
wait_s=${5:-90}
[ -d "$here/node_modules/puppeteer-core" ] || (cd "$here" && npm install --no-audit --no-fund --silent)
server=
site=$(mktemp -d)
trap '[ -n "$server" ] && kill "$server" 2>/dev/null; rm -rf "$site"' EXIT
ln -s "$app" "$site/app"
ln -s "$bag" "$site/bag.mcap"
cp "$root/docs/foxglove_layout.json" "$site/layout.json"
port=$(python3 -c 'import socket; s = socket.socket(); s.bind(("127.0.0.1", 0)); print(s.getsockname()[1])')
python3 "$here/serve_range.py" "$site" "$port" &
server=$!
url="http://127.0.0.1:$port"
for _ in $(seq 50); do   # until the server answers (at most 5 s)
  python3 -c "import urllib.request as u; u.urlopen('$url/layout.json', timeout=1)" 2>/dev/null && break
  sleep 0.1
done
node "$here/screenshot.mjs" "$url/app/index.html" "$url/bag.mcap" "$url/layout.json" "$out" "$time" "$wait_s"

#!/usr/bin/env bash
# Build Lichtblick's web app (the open-source fork of Foxglove Studio) from a source
# checkout, for screenshot.sh. Tried on lichtblick-suite/lichtblick 66adecb99ca4
# (2026-08-07, version 1.28.1) with node 20 and corepack's yarn 4.17.
#
#   scripts/viewer_screenshot/build_lichtblick.sh LICHTBLICK_SRC
#
# Writes LICHTBLICK_SRC/web/.webpack. Two local adjustments, both for a package
# registry that lacks some of the versions the lockfile names (as the mirror on the
# project's machines does). They rewrite the checkout's package.json and yarn.lock and
# one file under node_modules, none of the app's source:
#   - yarn resolutions pin five packages to the newest versions such a registry holds
#     (@lichtblick/rosbag2, rosbag2-web, tsconfig, eslint-plugin; flatbuffers_reflection);
#   - the older @lichtblick/tsconfig sets moduleResolution "node", which TypeScript 6
#     rejects as deprecated unless told to ignore it.
# On a registry with every version, set KEEP_LOCKFILE=1 to build from the lockfile as is.
set -euo pipefail
src=$(cd "$1" && pwd)
export COREPACK_ENABLE_DOWNLOAD_PROMPT=0 COREPACK_NPM_REGISTRY=${COREPACK_NPM_REGISTRY:-https://registry.npmjs.org}
export YARN_NPM_REGISTRY_SERVER=${YARN_NPM_REGISTRY_SERVER:-https://registry.npmjs.org}
export ELECTRON_SKIP_BINARY_DOWNLOAD=1 PLAYWRIGHT_SKIP_BROWSER_DOWNLOAD=1 PUPPETEER_SKIP_DOWNLOAD=1 HUSKY=0
cd "$src"
if [ -z "${KEEP_LOCKFILE:-}" ]; then
  python3 - <<'PY'
import json
with open('package.json') as f:
    pkg = json.load(f)
pkg.setdefault('resolutions', {}).update({
    '@lichtblick/rosbag2': '1.0.0', '@lichtblick/rosbag2-web': '1.0.0',
    '@lichtblick/tsconfig': '1.0.0', '@lichtblick/eslint-plugin': '1.0.4',
    'flatbuffers_reflection': '0.0.7'})
with open('package.json', 'w') as f:
    f.write(json.dumps(pkg, indent=2) + '\n')
PY
  corepack yarn install --no-immutable
  base=node_modules/@lichtblick/tsconfig/base.json
  grep -q ignoreDeprecations "$base" || \
    sed -i 's/"moduleResolution": "node",/"moduleResolution": "node",\n    "ignoreDeprecations": "6.0",/' "$base"
else
  corepack yarn install --immutable
fi
corepack yarn web:build:dev
echo "built $src/web/.webpack"

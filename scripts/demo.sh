#!/usr/bin/env bash
# Set up (idempotent), then run the main job with its defaults into ./out:
# bake the tiles at depth 2 m, then composite the paper's 8x5 pool and light its walls.
set -euo pipefail
cd "$(dirname "$0")/.."
scripts/setup.sh
.venv/bin/caustics info
.venv/bin/caustics bake --depth 2.0 --out out/bake
.venv/bin/caustics pool --bake out/bake --size 8x5 --out out/pool
echo "demo: bake in out/bake (see out/bake/contact_sheet.png), pool in out/pool (floor_preview.gif, box.png: floor and walls)"

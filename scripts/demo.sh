#!/usr/bin/env bash
# Set up (idempotent), then run the main job with its defaults into ./out.
set -euo pipefail
cd "$(dirname "$0")/.."
scripts/setup.sh
mkdir -p out
.venv/bin/caustics info
.venv/bin/caustics tiling 8x5 --seed 0 --json out/tiling.json --png out/tiling.png
echo "wrote out/tiling.json and out/tiling.png"

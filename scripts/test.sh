#!/usr/bin/env bash
# Set up (idempotent), then lint and run the whole test suite.
set -euo pipefail
cd "$(dirname "$0")/.."
scripts/setup.sh
# tests/test_example.py opens the exported WebGL 2 page in headless Chromium
# (the demo and the tool need no browser, so setup.sh does not install it).
if ! command -v chromium >/dev/null 2>&1; then
    if [ "$(id -u)" -eq 0 ]; then
        apt-get update -qq && apt-get install -y -qq chromium
    else
        sudo apt-get update -qq && sudo apt-get install -y -qq chromium
    fi
fi
.venv/bin/ruff check caustics tests benchmarks
.venv/bin/python -m pytest -q "$@"

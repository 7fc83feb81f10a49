#!/usr/bin/env bash
# Set up (idempotent), then lint and run the whole test suite (what CI runs).
# --quick: the fast tier only, for while you work (no slow, subprocess, browser,
# cluster, install or fuzz tests); any other arguments go to pytest.
set -euo pipefail
marks=()
if [ "${1:-}" = "--quick" ]; then
    shift
    marks=(-m "not (slow or subprocess or browser or cluster or install or fuzz)")
fi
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
.venv/bin/python -m pytest -q "${marks[@]}" "$@"

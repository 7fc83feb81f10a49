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
# The tests' own tools, which the demo and the tool do not need (so setup.sh does
# not install them): tests/test_example.py opens the exported WebGL 2 page in
# headless Chromium, tests/test_video.py reads the videos' colour tags with ffprobe.
test_pkgs=()
command -v chromium >/dev/null 2>&1 || test_pkgs+=(chromium)
command -v ffprobe >/dev/null 2>&1 || test_pkgs+=(ffmpeg)
if [ ${#test_pkgs[@]} -gt 0 ]; then
    sudo_cmd=""
    [ "$(id -u)" -eq 0 ] || sudo_cmd=sudo
    $sudo_cmd apt-get update -qq
    DEBIAN_FRONTEND=noninteractive $sudo_cmd apt-get install -y -qq "${test_pkgs[@]}" >/dev/null
fi
.venv/bin/ruff check caustics tests benchmarks
.venv/bin/python -m pytest -q "${marks[@]}" "$@"

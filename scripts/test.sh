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
# headless Chromium, tests/test_video.py reads the videos' colour tags with ffprobe,
# tests/test_ports.py remakes the shader ports (SPIRV-Cross, naga) and runs them on
# Vulkan on the CPU (lavapipe), tests/test_gltf.py runs the Khronos glTF validator,
# tests/test_containers.py ktx-parse (node) and tests/test_three.py three.js.
test_pkgs=()
command -v chromium >/dev/null 2>&1 || test_pkgs+=(chromium)
command -v ffprobe >/dev/null 2>&1 || test_pkgs+=(ffmpeg)
command -v spirv-cross >/dev/null 2>&1 || test_pkgs+=(spirv-cross)
ls /usr/share/vulkan/icd.d/lvp_icd*.json >/dev/null 2>&1 || test_pkgs+=(mesa-vulkan-drivers)
ldconfig -p 2>/dev/null | grep -q 'libvulkan.so.1 ' || test_pkgs+=(libvulkan1)
command -v npm >/dev/null 2>&1 || test_pkgs+=(nodejs npm)
if [ ${#test_pkgs[@]} -gt 0 ]; then
    sudo_cmd=""
    [ "$(id -u)" -eq 0 ] || sudo_cmd=sudo
    $sudo_cmd apt-get update -qq
    DEBIAN_FRONTEND=noninteractive $sudo_cmd apt-get install -y -qq "${test_pkgs[@]}" >/dev/null
fi
# tests/test_blender.py's bpy (Blender 5.0 as a module, Python 3.11), alone: its
# numpy<2 pin would move the whole suite to numpy 1 (docs/blender.md).
if ! .venv/bin/python -c "import importlib.util, sys; sys.exit(importlib.util.find_spec('bpy') is None)"; then
    echo "test: installing bpy for the Blender export's tests" >&2
    .venv/bin/python -m pip install -q --no-deps bpy==5.0.1
fi
# naga (GLSL to WGSL, a Rust crate), pinned: the ports' text depends on its version.
export PATH="$HOME/.cargo/bin:$PATH"
if [ "$(naga --version 2>/dev/null)" != "30.0.1" ]; then
    echo "test: installing naga-cli 30.0.1 with cargo (a few minutes, once)" >&2
    cargo install naga-cli --version 30.0.1 --locked --quiet
fi
# tests/test_gltf.py's Khronos glTF-Validator (npm's build, run by node), pinned, in the venv.
if [ ! -d .venv/gltf-validator/node_modules/gltf-validator ]; then
    echo "test: installing the Khronos glTF validator with npm" >&2
    npm install --silent --prefix .venv/gltf-validator gltf-validator@2.0.0-dev.3.10
fi
# tests/test_containers.py's independent KTX 2.0 reader, ktx-parse (npm), pinned, in the venv.
if [ ! -d .venv/ktx-parse/node_modules/ktx-parse ]; then
    echo "test: installing ktx-parse with npm" >&2
    npm install --silent --prefix .venv/ktx-parse ktx-parse@2.0.0
fi
# tests/test_three.py's three.js (npm), pinned as three.html's header names it, in the venv.
if [ ! -d .venv/three/node_modules/three ]; then
    echo "test: installing three.js with npm" >&2
    npm install --silent --prefix .venv/three three@0.187.0
fi
.venv/bin/ruff check caustics tests benchmarks scripts
.venv/bin/python -m pytest -q "${marks[@]}" "$@"

#!/usr/bin/env bash
# Idempotent set-up: system GL libraries (Mesa EGL + llvmpipe, OSMesa) and a local
# virtual environment in .venv with caustics installed in editable mode.
# A second run only checks and returns in about a second.
set -euo pipefail
cd "$(dirname "$0")/.."

need_pkgs=()
have_lib() { ldconfig -p 2>/dev/null | grep -q "$1"; }
have_lib 'libEGL.so.1 '        || need_pkgs+=(libegl1)
have_lib 'libEGL_mesa.so.0 '   || need_pkgs+=(libegl-mesa0)
have_lib 'libOSMesa.so.8 '     || need_pkgs+=(libosmesa6)
have_lib 'libgbm.so.1 '        || need_pkgs+=(libgbm1)
ls /usr/lib/*/dri/swrast_dri.so >/dev/null 2>&1 || need_pkgs+=(libgl1-mesa-dri)
# The GLSL reference compiler: the tests check that the mapping shader is valid GLSL ES 3.00.
command -v glslangValidator >/dev/null || need_pkgs+=(glslang-tools)
if [ ${#need_pkgs[@]} -gt 0 ]; then
    echo "setup: installing system packages: ${need_pkgs[*]}" >&2
    sudo_cmd=""
    [ "$(id -u)" -eq 0 ] || sudo_cmd="sudo"
    if ! command -v apt-get >/dev/null; then
        echo "setup: error: missing ${need_pkgs[*]} and no apt-get: install Mesa EGL, OSMesa and glslang with your package manager" >&2
        exit 1
    fi
    $sudo_cmd apt-get update -qq
    DEBIAN_FRONTEND=noninteractive $sudo_cmd apt-get install -y -qq "${need_pkgs[@]}" >/dev/null
fi

python=${PYTHON:-python3}
if [ ! -x .venv/bin/python ]; then
    "$python" -m venv .venv
fi
stamp=.venv/.caustics-installed
want=$(cat setup.cfg pyproject.toml | sha256sum | cut -d' ' -f1)
if [ "$(cat "$stamp" 2>/dev/null)" != "$want" ]; then
    echo "setup: installing caustics and its Python dependencies into .venv" >&2
    .venv/bin/python -m pip install -q --upgrade pip
    .venv/bin/python -m pip install -q -e '.[test]'
    echo "$want" > "$stamp"
fi

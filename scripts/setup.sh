#!/usr/bin/env bash
# Set up mitsdf on a fresh Debian 12 machine (root) or re-check an existing set-up quickly.
# - a libLLVM that Dr.Jit can use (>= 16; Debian 12's default 14/15 cannot: see mitsdf/platform/llvm.py)
# - a virtual environment .venv with mitsdf installed (editable) and every extra (test, video,
#   cluster, mesh, grids), so that both README commands give the whole package
set -euo pipefail
cd "$(dirname "$0")/.."

have_llvm() {
    for v in 16 17 18 19 20 21 22 23; do
        compgen -G "/usr/lib/*/libLLVM-$v.so*" >/dev/null && return 0
        compgen -G "/usr/lib/*/libLLVM.so.$v*" >/dev/null && return 0
    done
    return 1
}
if ! have_llvm; then
    echo "setup: installing libllvm19 (Dr.Jit needs LLVM >= 16)"
    if [ "$(id -u)" = 0 ]; then SUDO=""; else SUDO="sudo"; fi
    $SUDO apt-get update -qq
    DEBIAN_FRONTEND=noninteractive $SUDO apt-get install -y -qq libllvm19 >/dev/null
fi

# Open3D (the grids extra: mitsdf.grid_from_mesh) loads the system's libusb-1.0 on import.
if ! compgen -G "/usr/lib/*/libusb-1.0.so.0" >/dev/null && ! compgen -G "/lib/*/libusb-1.0.so.0" >/dev/null; then
    echo "setup: installing libusb-1.0-0 (Open3D needs it)"
    if [ "$(id -u)" = 0 ]; then SUDO=""; else SUDO="sudo"; fi
    $SUDO apt-get update -qq
    DEBIAN_FRONTEND=noninteractive $SUDO apt-get install -y -qq libusb-1.0-0 >/dev/null
fi

PY=${PYTHON:-python3}
if [ ! -x .venv/bin/python ]; then
    echo "setup: creating .venv"
    "$PY" -m venv .venv
fi
# Re-install only when the package definition changed.
stamp=.venv/.mitsdf-setup
want=$(sha256sum pyproject.toml | cut -d' ' -f1)
if [ ! -f "$stamp" ] || [ "$(cat "$stamp")" != "$want" ]; then
    echo "setup: installing mitsdf and its dependencies into .venv"
    if ! .venv/bin/python -m pip install -q --disable-pip-version-check -e '.[test,video,cluster,mesh,grids]' \
            > .venv/pip.log 2>&1; then
        cat .venv/pip.log
        exit 1
    fi
    echo "$want" > "$stamp"
fi

#!/usr/bin/env bash
# Installs what rtsceres needs on Debian 12 and builds it into ./.venv.
# Sourced by scripts/demo.sh and scripts/test.sh; safe to run again (idempotent).
set -euo pipefail
cd "$(dirname "${BASH_SOURCE[0]}")/.."

as_root() { if [ "$(id -u)" -eq 0 ]; then "$@"; else sudo "$@"; fi; }

packages=(g++ cmake make libeigen3-dev libceres-dev libgtest-dev libembree-dev)
# URDF consumers the tests load the exported file with: urdfdom's check_urdf and Orocos KDL
# (PyKDL imports only in Debian's own python3).
packages+=(liburdfdom-tools python3-pykdl)
# The live view's browser tests drive Debian's chromium (Playwright with the system browser: no
# browser download).
packages+=(chromium)
# Debian's own python3 ships venv and the C headers separately.
python3 -c 'import ensurepip, venv' 2>/dev/null || packages+=(python3-venv)
python3 - <<'PY' || packages+=(python3-dev)
import os, sys, sysconfig
sys.exit(not os.path.exists(os.path.join(sysconfig.get_paths()["include"], "Python.h")))
PY

echo "==> apt-get install ${packages[*]}"
as_root env DEBIAN_FRONTEND=noninteractive apt-get update -q
as_root env DEBIAN_FRONTEND=noninteractive apt-get install -y -q --no-install-recommends "${packages[@]}"

if [ ! -x .venv/bin/python ]; then
  echo "==> python3 -m venv .venv"
  python3 -m venv .venv
fi
# RTSCERES_BUILD_DIR (set by scripts/test.sh): build the extension in that directory with the C++
# tests too, so that ctest runs in the very Release build the extension came from (one build, not
# two). Without it (scripts/demo.sh) only the extension is built, in scikit-build-core's own directory.
# That build directory must stay configurable after pip is done (ctest re-runs CMake when a test
# target's inputs change), so it is built without pip's temporary build environment: the build
# requirements of pyproject.toml go into .venv itself.
build_settings=()
.venv/bin/python -m pip install -q --upgrade pip
if [ -n "${RTSCERES_BUILD_DIR:-}" ]; then
  .venv/bin/python -m pip install -q "scikit-build-core>=0.10" "pybind11==3.1.0"
  build_settings=(--no-build-isolation --config-settings=build-dir="${RTSCERES_BUILD_DIR}"
                  --config-settings=cmake.define.RTSCERES_BUILD_TESTS=ON)
fi
echo "==> pip install .[test] ${build_settings[*]}"
CMAKE_BUILD_PARALLEL_LEVEL="${CMAKE_BUILD_PARALLEL_LEVEL:-$(nproc)}" .venv/bin/python -m pip install -q ".[test]" \
  "${build_settings[@]}"

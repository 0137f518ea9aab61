#!/usr/bin/env bash
# Regenerates python/rtsceres/_core.pyi from the installed extension (run after changing a binding;
# tests/python/test_stubs.py fails while the checked-in stub is out of date).
set -euo pipefail
cd "$(dirname "${BASH_SOURCE[0]}")/.."
python="${PYTHON:-.venv/bin/python}"
out="$(mktemp -d)"
RTSCERES_RAW_BINDINGS=1 "$python" -m pybind11_stubgen rtsceres._core -o "$out"
cp "$out/rtsceres/_core.pyi" python/rtsceres/_core.pyi
rm -rf "$out"
echo "wrote python/rtsceres/_core.pyi"

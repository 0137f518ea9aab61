#!/usr/bin/env bash
# Sets up everything (scripts/setup.sh), then runs every test: the C++ tests with ctest and the
# Python tests with pytest.
set -euo pipefail
cd "$(dirname "${BASH_SOURCE[0]}")/.."
source scripts/setup.sh

jobs="${CMAKE_BUILD_PARALLEL_LEVEL:-$(nproc)}"
echo "==> ctest (setup took ${SECONDS} s)"
cmake -S . -B build/ctest -DRTSCERES_BUILD_TESTS=ON -DCMAKE_BUILD_TYPE=Release > build-ctest-configure.log \
  || { cat build-ctest-configure.log; exit 1; }
rm -f build-ctest-configure.log
cmake --build build/ctest --parallel "$jobs"
ctest --test-dir build/ctest --output-on-failure --parallel "$jobs"

echo "==> pytest (${SECONDS} s since the start)"
.venv/bin/python -m pytest tests/python

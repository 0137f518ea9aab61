#!/usr/bin/env bash
# Prints one hash of everything the sanitized C++ build compiles and runs: the library, its
# bindings' sources, the C++ tests, the CMake files and the sanitizer script itself (tracked files
# only, by content). scripts/sanitize.sh records it in .ci/sanitized after a clean pass; .ci/run
# runs the sanitizer again whenever the hash differs from that record.
set -euo pipefail
cd "$(dirname "${BASH_SOURCE[0]}")/.."
git ls-files -s -- CMakeLists.txt cmake cpp tests/cpp scripts/sanitize.sh | sha256sum | cut -d' ' -f1

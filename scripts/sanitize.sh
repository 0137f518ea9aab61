#!/usr/bin/env bash
# Builds the C++ library and its tests with AddressSanitizer and UndefinedBehaviorSanitizer in a
# build directory of its own and runs ctest there (for CI). Any report fails the run: ASan and
# UBSan halt on the first error and print a stack trace.
#
#   bash scripts/sanitize.sh [build-dir]     # default build/asan (or $RTSCERES_SANITIZE_BUILD_DIR)
#
# Needs the C++ dependencies of scripts/setup.sh (g++ or clang++, cmake, Eigen, Ceres, GoogleTest);
# the Python extension is not built. The flags are also exported as CXXFLAGS / LDFLAGS, so the
# consumer test (a separate CMake project that links the installed, sanitized library) is built
# with them too. Extra sanitizer options can be appended through ASAN_OPTIONS / UBSAN_OPTIONS.
set -euo pipefail

# The whole script is one function, parsed before it runs: editing the file during a run (bash
# reads scripts incrementally) cannot change what the run does.
main() {
  local repo build_dir jobs sanitizers
  repo="$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)"
  # A build directory given by the caller is relative to the caller's directory; the default is
  # build/asan in the repository.
  if [[ $# -ge 1 ]]; then
    build_dir="$(realpath -m -- "$1")"
  elif [[ -n "${RTSCERES_SANITIZE_BUILD_DIR:-}" ]]; then
    build_dir="$(realpath -m -- "${RTSCERES_SANITIZE_BUILD_DIR}")"
  else
    build_dir="${repo}/build/asan"
  fi
  cd "${repo}"
  jobs="${CMAKE_BUILD_PARALLEL_LEVEL:-$(nproc)}"

  # Under ASan (__SANITIZE_ADDRESS__) Eigen stops trusting glibc's 16-byte aligned malloc and uses
  # its own "handmade" aligned allocator, which stores an offset in front of each block. The
  # installed libceres is built without ASan and allocates Eigen matrices with plain malloc; ours
  # would free them with handmade_aligned_free (and vice versa): heap-buffer-overflow / bad-free in
  # Eigen's Memory.h, e.g. in ceres::GradientChecker::ProbeResults. EIGEN_MALLOC_ALREADY_ALIGNED=1
  # keeps the two sides on the same allocator; glibc on x86-64 aligns to 16 bytes, all that the
  # baseline SSE2 vectorisation (EIGEN_MAX_ALIGN_BYTES = 16) needs.
  sanitizers="-fsanitize=address,undefined -fno-sanitize-recover=undefined -fno-omit-frame-pointer"
  sanitizers="${sanitizers} -DEIGEN_MALLOC_ALREADY_ALIGNED=1"
  export CXXFLAGS="${sanitizers} ${CXXFLAGS:-}"
  export CFLAGS="${sanitizers} ${CFLAGS:-}"
  export LDFLAGS="-fsanitize=address,undefined ${LDFLAGS:-}"
  # halt_on_error: stop at the first report; abort_on_error: a non-zero exit ctest sees.
  export ASAN_OPTIONS="halt_on_error=1:abort_on_error=1:detect_leaks=1:check_initialization_order=1:strict_init_order=1:detect_stack_use_after_return=1${ASAN_OPTIONS:+:${ASAN_OPTIONS}}"
  export UBSAN_OPTIONS="print_stacktrace=1:halt_on_error=1${UBSAN_OPTIONS:+:${UBSAN_OPTIONS}}"

  echo "==> configure ${build_dir} (RelWithDebInfo at -O1, ASan + UBSan)"
  # -O1 without NDEBUG: the assertions of Eigen and of the library stay on in this build.
  # -g1 (line tables) is all the sanitizers' stack traces need; full -g makes the Eigen/Ceres
  # template-heavy tests compile 1.5x slower and their objects 3x larger.
  cmake -S . -B "${build_dir}" \
    -DCMAKE_BUILD_TYPE=RelWithDebInfo \
    -DCMAKE_CXX_FLAGS="${CXXFLAGS}" \
    -DCMAKE_CXX_FLAGS_RELWITHDEBINFO="-O1 -g1" \
    -DCMAKE_EXE_LINKER_FLAGS="${LDFLAGS}" \
    -DCMAKE_SHARED_LINKER_FLAGS="${LDFLAGS}" \
    -DRTSCERES_BUILD_TESTS=ON \
    -DRTSCERES_BUILD_PYTHON=OFF

  echo "==> build"
  cmake --build "${build_dir}" --parallel "${jobs}"

  echo "==> ctest (sanitized)"
  # Sanitized code runs several times slower: a generous per-test timeout.
  # headers_self_contained only compiles (the plain ctest run has it); nothing there to sanitize.
  ctest --test-dir "${build_dir}" --output-on-failure --parallel "${jobs}" --timeout 1800 \
    --exclude-regex '^headers_self_contained$'

  # The sources this pass was clean on (commit .ci/sanitized with them; .ci/run compares).
  if git -C "${repo}" rev-parse --is-inside-work-tree >/dev/null 2>&1; then
    bash "${repo}/scripts/cpp_sources_hash.sh" > "${repo}/.ci/sanitized"
    echo "==> clean; recorded the C++ sources' hash in .ci/sanitized"
  fi
}

main "$@"
exit $?

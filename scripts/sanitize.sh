#!/usr/bin/env bash
# AddressSanitizer + UndefinedBehaviorSanitizer build of the C library and its
# C tests (tests/c, tests/stress, tests/glsl; no plugin) in its own build
# folder, then ctest there. The CPU backend's run-time paths are all covered:
# the suite has *_scalar_kernels (SPHNB_CPU_KERNEL=scalar) and
# *_double_precision (SPHNB_CPU_PRECISION=double) variants of the search tests.
# Usage: scripts/sanitize.sh [BUILD_DIR]   (default build-asan)
set -euo pipefail
cd "$(dirname "$0")/.."
build=${1:-build-asan}
flags="-fsanitize=address,undefined -fno-sanitize-recover=undefined -fno-omit-frame-pointer"
cmake -S . -B "$build" -DCMAKE_BUILD_TYPE=RelWithDebInfo \
  -DCMAKE_C_FLAGS="$flags" -DCMAKE_EXE_LINKER_FLAGS="-fsanitize=address,undefined" \
  -DCMAKE_SHARED_LINKER_FLAGS="-fsanitize=address,undefined" \
  -DSPHNB_WITH_PLUGIN=OFF -DSPHNB_BUILD_BENCH=OFF -DSPHNB_FUZZ_SECONDS=15 >/dev/null
cmake --build "$build" -j"$(nproc)"
cd "$build"
# Leaks are errors too; Mesa's llvmpipe keeps some process-lifetime
# allocations, which tests/stress/lsan.supp suppresses (nothing of sphnb).
export ASAN_OPTIONS="detect_leaks=1:abort_on_error=0:strict_string_checks=1:detect_stack_use_after_return=1"
export LSAN_OPTIONS="suppressions=$PWD/../tests/stress/lsan.supp:print_suppressions=0"
export UBSAN_OPTIONS="print_stacktrace=1:halt_on_error=1"
# install: a separate project linked without the sanitizer runtime;
# large: 10M particles (runs in the main build).
ctest --output-on-failure -j"$(nproc)" -E "^install|stress_large"

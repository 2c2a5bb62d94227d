#!/usr/bin/env bash
# Sets up a fresh Debian 12 machine, builds sphnb with every part, and runs
# the whole test suite under ctest. Usage: scripts/test.sh [BUILD_DIR]
set -euo pipefail
cd "$(dirname "$0")/.."
build=${1:-build}
scripts/install-deps.sh
cmake -S . -B "$build" -DCMAKE_BUILD_TYPE=Release
cmake --build "$build" -j"$(nproc)"
# Stress checks (tests/stress): ASan+UBSan build and ctest, valgrind memcheck
# of the CPU tests, libFuzzer on the C API; the main ctest summary comes last.
scripts/sanitize.sh
scripts/valgrind.sh "$build"
scripts/fuzz.sh 20
cd "$build"
ctest --output-on-failure -j"$(nproc)"

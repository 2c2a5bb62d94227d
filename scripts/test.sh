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
# ctest lists the skipped tests (real frames absent, no MPI) after its
# summary: the summary line is repeated last, so the run ends with its count
log=$(mktemp)
status=0
ctest --output-on-failure -j"$(nproc)" 2>&1 | tee "$log" || status=$?
grep -E "tests passed, [0-9]+ tests? failed out of [0-9]+" "$log" | tail -1
rm -f "$log"
exit $status

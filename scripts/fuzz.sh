#!/usr/bin/env bash
# libFuzzer run of tests/stress/fuzz_search.c (every input checked against the
# brute force): a clang build with coverage, ASan and UBSan in its own folder,
# then ctest stress_libfuzzer for SECONDS (default 30). New inputs go to
# BUILD/tests/stress/libfuzzer_corpus, failing ones to .../fuzz_findings/.
# Without clang it says so and exits 0 (the gcc driver still runs in ctest).
# Usage: scripts/fuzz.sh [SECONDS] [BUILD_DIR]   (default 30 build-fuzz)
set -euo pipefail
cd "$(dirname "$0")/.."
seconds=${1:-30}
build=${2:-build-fuzz}
if ! command -v clang >/dev/null; then
  echo "fuzz.sh: clang not installed, libFuzzer run skipped"
  exit 0
fi
flags="-fsanitize=fuzzer-no-link,address,undefined -fno-sanitize-recover=undefined -fno-omit-frame-pointer"
cmake -S . -B "$build" -DCMAKE_C_COMPILER=clang -DCMAKE_BUILD_TYPE=RelWithDebInfo \
  -DCMAKE_C_FLAGS="$flags" -DCMAKE_EXE_LINKER_FLAGS="-fsanitize=address,undefined" \
  -DCMAKE_SHARED_LINKER_FLAGS="-fsanitize=address,undefined" \
  -DSPHNB_WITH_GLSL=OFF -DSPHNB_WITH_PLUGIN=OFF -DSPHNB_BUILD_BENCH=OFF -DSPHNB_BUILD_CLI=OFF \
  -DSPHNB_LIBFUZZER=ON -DSPHNB_FUZZ_SECONDS="$seconds" >/dev/null
cmake --build "$build" -j"$(nproc)" --target fuzz_search_libfuzzer
cd "$build"
ctest --output-on-failure -R stress_libfuzzer

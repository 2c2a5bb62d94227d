#!/usr/bin/env bash
# valgrind memcheck over the CPU backend tests of an existing build (default
# build/): invalid reads/writes, uses of uninitialised values and leaks are
# errors (--error-exitcode=1 --leak-check=full). The AVX2 kernels (picked at
# run time on this machine), the scalar kernels (SPHNB_CPU_KERNEL=scalar) and
# double precision throughout (SPHNB_CPU_PRECISION=double) are all run.
# The fuzz corpus is replayed, not mutated: valgrind does x87 arithmetic in
# 64-bit precision, so the CPU backend's long double cell coordinates (extent
# above 2^36 r) come out less precise than LDBL_EPSILON promises and mutated
# inputs of that kind mismatch under valgrind only (exact natively).
# Usage: scripts/valgrind.sh [BUILD_DIR]
set -euo pipefail
cd "$(dirname "$0")/.."
build=$(cd "${1:-build}" && pwd)
corpus=$PWD/tests/stress/corpus
vg=(valgrind --error-exitcode=1 --leak-check=full --errors-for-leak-kinds=definite,indirect
    --show-leak-kinds=definite,indirect -q)
log=$(mktemp -d)
jobs=(
  "default|$build/tests/c/test_api"
  "default|$build/tests/c/test_search"
  "default|$build/tests/c/test_skin"
  "default|$build/tests/stress/test_metamorphic permutation_cpu"
  "default|$build/tests/stress/test_adversarial denormals_cpu"
  "default|$build/tests/stress/fuzz_search_driver --seconds 0 $corpus"
  "SPHNB_CPU_KERNEL=scalar|$build/tests/stress/fuzz_search_driver --seconds 0 $corpus"
  "SPHNB_CPU_PRECISION=double|$build/tests/stress/fuzz_search_driver --seconds 0 $corpus"
  "SPHNB_CPU_KERNEL=scalar|$build/tests/stress/test_metamorphic scaling_cpu"
  "SPHNB_CPU_PRECISION=double|$build/tests/stress/test_adversarial cell_boundaries_cpu"
)
run_one() {
  local env=${1%%|*} cmd=${1#*|} name
  name=$(echo "$env $cmd" | tr -c 'A-Za-z0-9_' '_' | tail -c 80)
  local t0=$SECONDS
  if env ${env/default/SPHNB_VALGRIND=1} "${vg[@]}" $cmd >"$log/$name.log" 2>&1; then
    echo "valgrind: clean  ($((SECONDS - t0)) s) [$env] ${cmd#$build/}"
  else
    echo "valgrind: ERRORS ($((SECONDS - t0)) s) [$env] ${cmd#$build/}"; tail -40 "$log/$name.log"
    return 1
  fi
}
export -f run_one
export log build
export VG="${vg[*]}"
status=0
for j in "${jobs[@]}"; do echo "$j"; done |
  xargs -P "$(nproc)" -I{} bash -c 'vg=($VG); run_one "$@"' _ {} || status=1
rm -rf "$log"
[ $status -eq 0 ] && echo "valgrind: all ${#jobs[@]} runs clean"
exit $status

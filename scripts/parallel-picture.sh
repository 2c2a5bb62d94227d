#!/bin/sh
# docs/parallel.png: the bundled dam break searched by SPH Neighbors on 2 MPI
# ranks, coloured by NeighborCount and by owning rank (scripts/parallel_picture.py).
# Needs a build with the plugin (cmake --build build), xvfb-run and mpirun.
# Usage: scripts/parallel-picture.sh [RANKS [OUT.png]]   (BUILD_DIR: default build)
set -u
cd "$(dirname "$0")/.."
ranks=${1:-2}
out=${2:-docs/parallel.png}
plugin=${BUILD_DIR:-build}/lib/paraview-5.11/plugins/SPHNeighbors/SPHNeighbors.so
[ -f "$plugin" ] || { echo "parallel-picture: $plugin not built" >&2; exit 1; }
# As root Open MPI wants to be told; more ranks than cores needs --oversubscribe.
# A run whose X server or MPI job died before the script's verdict (rank 1
# losing its X connection happened here once in five runs) is tried again,
# three times, on another display.
tries=0
while :; do
  tries=$((tries + 1))
  log=$(mktemp)
  # pvbatch can hang at exit (loguru): SIGKILL to the whole group after 120 s.
  timeout -s KILL "${SPHNB_PICTURE_TIMEOUT:-120}" xvfb-run -a -n $(( $$ % 400 + 100 + tries * 37 )) -s "-screen 0 1280x1024x24" \
    mpirun --allow-run-as-root --oversubscribe -np "$ranks" \
    pvbatch scripts/parallel_picture.py --plugin "$plugin" \
      --input data/dam_break_10k.csv --out "$out" > "$log" 2>&1
  rc=$?
  cat "$log"
  # The script's verdict line (its exit status under mpirun says nothing).
  if grep -q "^parallel_picture: check passed" "$log"; then rm -f "$log"; exit 0; fi
  if grep -q "^parallel_picture: FAIL" "$log"; then rm -f "$log"; exit 1; fi
  rm -f "$log"
  [ $tries -ge 3 ] && exit $rc
  echo "parallel-picture: exit code $rc, retrying" >&2
done

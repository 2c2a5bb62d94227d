#!/usr/bin/env bash
# The main job: builds sphnb with the ParaView plugin into build/, runs the
# SPH Neighbors filter in pvbatch on the bundled dam break (data/, 10,000
# particles, r = 0.02), writes
#   out/dam_break_neighbors.vtp   points, NeighborCount, one line per pair
#   out/dam_break_neighbors.png   particles coloured by NeighborCount, legend
# and prints a summary (N, pairs, min / mean / max count, backend, time).
#
# Usage: scripts/main-job.sh [INPUT [RADIUS]]
#   INPUT   particle file (.csv with x,y,z columns, or any file ParaView reads),
#           default data/dam_break_10k.csv
#   RADIUS  search radius, default 0.02; 0 lets the filter choose it
# Environment: SPHNB_WITH_GLSL=ON|OFF (default ON), BUILD_DIR (default build),
#   SPHNB_UPDATE_DOCS=1 also copies the picture to docs/main_job.png.
set -euo pipefail
cd "$(dirname "$0")/.."
input=${1:-data/dam_break_10k.csv}
radius=${2:-0.02}
build=${BUILD_DIR:-build}

scripts/install-deps.sh
cmake -S . -B "$build" -DCMAKE_BUILD_TYPE=Release -DSPHNB_WITH_PLUGIN=ON \
  -DSPHNB_WITH_GLSL="${SPHNB_WITH_GLSL:-ON}" >/dev/null
cmake --build "$build" -j"$(nproc)" >/dev/null
plugin="$build/lib/paraview-5.11/plugins/SPHNeighbors/SPHNeighbors.so"
[ -f "$plugin" ] || { echo "main-job: $plugin was not built (is ParaView installed?)" >&2; exit 1; }

mkdir -p out
rm -f out/dam_break_neighbors.vtp out/dam_break_neighbors.png
# Debian's ParaView renders through GLX only: a private X server. The display
# search starts at a random number, and a run whose X server vanished (two
# xvfb-run -a racing) is retried.
for try in 1 2 3; do
  rc=0
  xvfb-run -a -n $((RANDOM % 400 + 100)) -s "-screen 0 1280x1024x24" \
    pvbatch plugin/scripts/sph_neighbors_job.py --plugin "$plugin" \
      --input "$input" --radius "$radius" \
      --vtp out/dam_break_neighbors.vtp --png out/dam_break_neighbors.png || rc=$?
  [ "$rc" -eq 0 ] && break
  [ "$rc" -eq 1 ] && exit 1
  echo "main-job: pvbatch exit code $rc, retrying with another display" >&2
done
[ "$rc" -eq 0 ] || exit "$rc"
[ -s out/dam_break_neighbors.vtp ] && [ -s out/dam_break_neighbors.png ] || {
  echo "main-job: outputs missing" >&2; exit 1; }
if [ "${SPHNB_UPDATE_DOCS:-0}" = 1 ]; then
  mkdir -p docs && cp out/dam_break_neighbors.png docs/main_job.png
fi

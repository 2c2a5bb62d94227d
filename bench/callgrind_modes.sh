#!/bin/sh
# Instruction counts of one search a mode (bench_modes), under callgrind:
# only what runs inside sphnb_search / sphnb_search_sets is counted, on one
# thread, so the numbers repeat to the instruction on a loaded machine.
#
#   bench/callgrind_modes.sh BENCH_MODES_BINARY [N]
#
# Prints "mode instructions hash" lines; compare two builds of the library
# with the same bench_modes.c (BENCHMARKS.md, "Instruction counts by mode").
set -eu
bin=$1
n=${2:-125000}
out=$(mktemp -d)
for mode in counts pairs pairs-any lists lists-any sink sink-any sets skin; do
    valgrind --tool=callgrind --toggle-collect='sphnb_search*' \
        --callgrind-out-file="$out/$mode.cg" "$bin" "$mode" "$n" > "$out/$mode.json" 2> "$out/$mode.log"
    ir=$(sed -n 's/^summary: //p' "$out/$mode.cg")
    hash=$(sed 's/.*"hash":"\([0-9a-f]*\)","sink":"\([0-9a-f]*\)".*/\1 \2/' "$out/$mode.json")
    echo "$mode $ir $hash"
done
rm -rf "$out"

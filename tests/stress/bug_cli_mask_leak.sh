#!/bin/sh
# Known bug (disabled ctest stress_bug_cli_mask_leak; found by scripts/sanitize.sh):
# sphnb-search leaks its --mask buffer (n + 1 bytes, lib/cli/sphnb_search.c
# make_sets) when the --mask file cannot be read. Exit 0 once fixed.
# Usage: bug_cli_mask_leak.sh SPHNB_SEARCH WORK_DIR
set -eu
cli=$1
work=$2
mkdir -p "$work"
python3 -c "import struct,sys; sys.stdout.buffer.write(struct.pack('<3000d', *[0.001 * i for i in range(3000)]))" > "$work/good.f64"
valgrind -q --leak-check=full --errors-for-leak-kinds=definite --error-exitcode=99 \
  "$cli" --radius 0.1 --mask "$work/missing.u8" "$work/good.f64" 2> "$work/valgrind.log" || rc=$?
cat "$work/valgrind.log"
[ "${rc:-0}" -ne 99 ]

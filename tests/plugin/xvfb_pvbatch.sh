#!/bin/sh
# Runs pvbatch under a private Xvfb: xvfb-run -a -s "-screen 0 1280x1024x24".
# The search for a free display starts at a random number (-n), and a run
# that dies because its X server went away (two xvfb-run -a racing for the
# same display) is retried, so parallel ctest runs do not collide.
# Usage: xvfb_pvbatch.sh SCRIPT.py [ARGS...]
tries=0
while :; do
  tries=$((tries + 1))
  start=$(( $$ % 500 + 100 + tries * 37 ))
  xvfb-run -a -n "$start" -s "-screen 0 1280x1024x24" pvbatch "$@"
  rc=$?
  # 0 pass, 1 checks failed, 77 skip: final. Anything else (SIGABRT from a
  # lost X connection, xvfb-run's own failure): try again, three times.
  case $rc in
    0|1|77) exit $rc ;;
  esac
  [ $tries -ge 3 ] && exit $rc
  echo "xvfb_pvbatch: exit code $rc, retrying with another display" >&2
done

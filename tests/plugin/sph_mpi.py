#!/usr/bin/env python3
"""SPH Neighbors under MPI against its serial answer (issue 16).

  sph_mpi.py --group bundled|frames --pvbatch PVBATCH [--mpirun MPIRUN]
             --work DIR -- SCRIPT_ARGS...

Run by the system Python: runs sph_parallel.py once serially (it writes the
reference), then under `mpirun --allow-run-as-root --oversubscribe -np N
pvbatch` for each N of --ranks (default 2 3), which compares. A ParaView that
hangs is killed with SIGKILL after --timeout seconds (pvbatch stuck in
loguru's signal handler ignores SIGTERM) and fails the test. Exit codes:
0 pass, 1 fail, 77 skip (no mpirun, or the script skipped: frames absent).
"""
import argparse
import os
import shutil
import sys

sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))
from exit_paths import SKIP, finish, headless_env, start  # noqa: E402

ap = argparse.ArgumentParser()
ap.add_argument("--group", required=True)
ap.add_argument("--pvbatch", required=True)
ap.add_argument("--mpirun", default="")
ap.add_argument("--work", required=True)
ap.add_argument("--ranks", default="2 3")
ap.add_argument("--timeout", type=float, default=80)
ap.add_argument("script_args", nargs=argparse.REMAINDER)
a = ap.parse_args()

mpirun = a.mpirun if a.mpirun and os.path.exists(a.mpirun) else shutil.which("mpirun")
if not mpirun:
    print("SKIP: mpirun not found (Debian: openmpi-bin, pulled in by mpi-default-bin)")
    sys.exit(SKIP)
script = os.path.join(os.path.dirname(os.path.abspath(__file__)), "sph_parallel.py")
args = [x for x in a.script_args if x != "--"]
work = os.path.join(a.work, a.group)
os.makedirs(work, exist_ok=True)
reference = os.path.join(work, "reference.npz")
if os.path.exists(reference):
    os.remove(reference)
common = [script, "--group", a.group, "--work", work, "--reference", reference] + args
env = headless_env()
env["OMPI_MCA_rmaps_base_oversubscribe"] = "1"

runs = [("serial", [a.pvbatch] + common)]
for n in a.ranks.split():
    runs.append(("%s ranks" % n, [mpirun, "--allow-run-as-root", "--oversubscribe", "-np", n,
                                   a.pvbatch] + common))
for n, (what, cmd) in enumerate(runs):
    print("== %s: %s" % (what, " ".join(cmd)), flush=True)
    verdict = "%s.%s.verdict" % (reference, what.split()[0])
    if os.path.exists(verdict):
        os.remove(verdict)
    rc, out = finish(start(cmd, env=env), a.timeout, what)
    # pvbatch's own log lines (the filter's INFO figures included) stay in the output.
    print(out, flush=True)
    if rc == SKIP and n == 0:
        sys.exit(SKIP)
    said = open(verdict).read().strip() if n > 0 and os.path.exists(verdict) else ""
    if rc != 0 or (n > 0 and not said.startswith("pass")):
        why = ("hung" if rc is None else "exit status %d" % rc if rc != 0
               else said or "no verdict written")
        print("FAIL: %s: %s" % (what, why))
        sys.exit(1)
print("sph_mpi %s: serial and %s ranks agree" % (a.group, " and ".join(a.ranks.split())))

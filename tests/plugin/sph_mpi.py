#!/usr/bin/env python3
"""SPH Neighbors under MPI against its serial answer (issue 16).

  sph_mpi.py --group bundled|frames --pvbatch PVBATCH [--mpirun MPIRUN]
             [--pvserver PVSERVER --pvpython PVPYTHON] --work DIR -- SCRIPT_ARGS...

Run by the system Python: runs sph_parallel.py once serially (it writes the
reference), then under `mpirun --allow-run-as-root --oversubscribe -np N
pvbatch` for each N of --ranks (default 2 3), which compares; with --pvserver
and --pvpython also from pvpython connected to `mpirun -np 2 pvserver`. A
ParaView that hangs is killed with SIGKILL after --timeout seconds (pvbatch
stuck in loguru's signal handler ignores SIGTERM) and fails the test. Exit
codes: 0 pass, 1 fail, 77 skip (no mpirun, or the script skipped: frames
absent).
"""
import argparse
import os
import shutil
import socket
import sys
import time

sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))
from exit_paths import SKIP, finish, free_port, headless_env, start  # noqa: E402

ap = argparse.ArgumentParser()
ap.add_argument("--group", required=True)
ap.add_argument("--pvbatch", required=True)
ap.add_argument("--mpirun", default="")
ap.add_argument("--pvserver", default="")
ap.add_argument("--pvpython", default="")
ap.add_argument("--work", required=True)
ap.add_argument("--ranks", default="2 3")
ap.add_argument("--timeout", type=float, default=80)
ap.add_argument("script_args", nargs=argparse.REMAINDER)
a = ap.parse_args()

mpirun = a.mpirun if a.mpirun and os.path.exists(a.mpirun) else shutil.which("mpirun")
if not mpirun:
    print("SKIP: mpirun not found (Debian: openmpi-bin, pulled in by mpi-default-bin)")
    sys.exit(SKIP)
mpi = [mpirun, "--allow-run-as-root", "--oversubscribe", "-np"]
script = os.path.join(os.path.dirname(os.path.abspath(__file__)), "sph_parallel.py")
args = [x for x in a.script_args if x != "--"]
work = os.path.join(a.work, a.group)
os.makedirs(work, exist_ok=True)
reference = os.path.join(work, "reference.npz")
if os.path.exists(reference):
    os.remove(reference)
common = [script, "--group", a.group, "--work", work, "--reference", reference] + args
env = headless_env()


def wait_listening(server, port):
    deadline = time.time() + a.timeout
    while time.time() < deadline and server.poll() is None:
        with socket.socket() as s:
            if s.connect_ex(("localhost", port)) == 0:
                return True
        time.sleep(0.2)
    return False


def run(what, cmd, verdict=None, server=None):
    """Runs cmd (beside a started server); False on a hang, a bad status or
    no "pass" verdict; exits 77 when the serial run skips."""
    print("== %s: %s" % (what, " ".join(cmd)), flush=True)
    if verdict and os.path.exists(verdict):
        os.remove(verdict)
    rc, out = finish(start(cmd, env=env), a.timeout, what)
    # pvbatch's own log lines (the filter's INFO figures included) stay in the output.
    print(out, flush=True)
    if server is not None:
        src, sout = finish(server, a.timeout, what + ": pvserver after the client left")
        print(sout, flush=True)
        rc = rc if src == 0 else src
    if rc == SKIP and verdict is None:
        sys.exit(SKIP)
    said = open(verdict).read().strip() if verdict and os.path.exists(verdict) else ""
    if rc != 0 or (verdict and not said.startswith("pass")):
        why = ("hung" if rc is None else "exit status %d" % rc if rc != 0
               else said or "no verdict written")
        print("FAIL: %s: %s" % (what, why))
        return False
    return True


ok = run("serial", [a.pvbatch] + common)
for n in a.ranks.split():
    verdict = os.path.join(work, "verdict.%s" % n)
    ok = run("%s ranks" % n, mpi + [n, a.pvbatch] + common + ["--verdict", verdict],
             verdict) and ok
if not (os.path.exists(a.pvserver) and os.path.exists(a.pvpython)):
    print("note: no pvserver / pvpython (%r, %r): the client-server run is left out"
          % (a.pvserver, a.pvpython))
else:
    port = free_port()
    server = start(mpi + ["2", a.pvserver, "--server-port=%d" % port], env=env)
    verdict = os.path.join(work, "verdict.pvserver")
    if not wait_listening(server, port):
        finish(server, 1, "pvserver")
        print("FAIL: mpirun -np 2 pvserver did not listen on port %d" % port)
        ok = False
    else:
        ok = run("pvpython + pvserver on 2 ranks",
                 [a.pvpython] + common + ["--verdict", verdict, "--connect", "localhost:%d" % port],
                 verdict, server) and ok
if not ok:
    sys.exit(1)
print("sph_mpi %s: serial and %s ranks agree" % (a.group, " and ".join(a.ranks.split())))

#!/usr/bin/env python3
"""Runs test_exit_paths in one mode, several times, and fails on a non-zero
status, a signal, a hang (the process is killed after --timeout seconds: a
process stuck in a signal handler ignores SIGTERM) or missing output.
Under --valgrind, memcheck errors (a write into memory libEGL freed at exit)
fail the run too."""
import argparse
import os
import subprocess
import sys

# What each mode must print (beyond a clean exit).
EXPECTED = {
    "alive": ["search ok"],
    "atexit-before": ["search ok", "after the hook, search:", "destroyed after the exit hook"],
    "atexit-after": ["search ok", "destroyed before the exit hook"],
    "late-destructor": ["search ok", "after the hook, search:", "destroyed after the exit hook",
                        "late destructor: done"],
    "late-destroy": ["search ok", "destroyed in the late destructor", "late destructor: done"],
    "other-thread": ["search ok", "destroyed on other threads"],
    "fork": ["search ok", "this process is a child of fork()",
             "parent searched after the fork"],
}


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--program", required=True)
    ap.add_argument("--module", required=True)
    ap.add_argument("--late", required=True)
    ap.add_argument("--mode", required=True, choices=sorted(EXPECTED))
    ap.add_argument("--runs", type=int, default=3)
    ap.add_argument("--timeout", type=float, default=None)
    ap.add_argument("--valgrind")
    a = ap.parse_args()
    cmd = [a.program, a.module, a.late, a.mode]
    timeout = a.timeout or (240 if a.valgrind else 30)
    env = dict(os.environ)
    if a.valgrind:
        # Mesa's disk shader cache compresses llvmpipe's compiled shaders,
        # padding and all, on a thread of its own: on a cold cache (a fresh
        # machine, as CI's) memcheck reports those uninitialised bytes in
        # swrast_dri and libzstd, whatever sphnb does. Without the cache the
        # run is the same on every machine and what is left is sphnb's.
        env["MESA_SHADER_CACHE_DISABLE"] = "true"
        supp = os.path.join(os.path.dirname(os.path.abspath(__file__)), "valgrind.supp")
        cmd = [a.valgrind, "-q", "--error-exitcode=99", "--leak-check=no",
               "--suppressions=" + supp,
               "--child-silent-after-fork=yes"] + cmd
    for run in range(a.runs):
        try:
            p = subprocess.run(cmd, capture_output=True, text=True, timeout=timeout, env=env)
        except subprocess.TimeoutExpired as e:
            out = (e.stdout or b"").decode(errors="replace") if isinstance(e.stdout, bytes) \
                else (e.stdout or "")
            print(out)
            print(f"FAIL: {a.mode} run {run + 1}: still running after {timeout:.0f} s (killed)")
            return 1
        print(p.stdout, end="")
        if "exit-paths: skipped:" in p.stdout:
            return 0
        if p.returncode != 0:
            print(p.stderr[-6000:], end="")
            why = f"signal {-p.returncode}" if p.returncode < 0 else f"status {p.returncode}"
            print(f"FAIL: {a.mode} run {run + 1}: ended with {why}")
            return 1
        missing = [m for m in EXPECTED[a.mode] if m not in p.stdout]
        if missing:
            print(p.stderr[-3000:], end="")
            print(f"FAIL: {a.mode} run {run + 1}: output lacks {missing}")
            return 1
    print(f"exit-paths: {a.mode}: {a.runs} run(s) ended cleanly")
    return 0


if __name__ == "__main__":
    sys.exit(main())

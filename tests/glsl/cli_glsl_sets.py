#!/usr/bin/env python3
"""sphnb-search --sets / --active / --mask: --backend glsl must write the
same counts and pairs files as --backend cpu, byte for byte, and name the
GLSL backend. Prints "skipped:" (ctest's SKIP_REGULAR_EXPRESSION) when GLSL
cannot start. (A CMake script cannot write the binary --sets / --mask files:
its strings hold no NUL bytes.)

    cli_glsl_sets.py --cli PATH --work DIR
"""
import argparse
import hashlib
import os
import random
import struct
import subprocess
import sys


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--cli", required=True)
    ap.add_argument("--work", required=True)
    a = ap.parse_args()
    os.makedirs(a.work, exist_ok=True)
    w = lambda name: os.path.join(a.work, name)
    rng = random.Random(11)
    n = 5001  # not a power of two
    with open(w("points.f64"), "wb") as f:
        for _ in range(n):
            f.write(struct.pack("<3d", rng.random(), rng.random(), rng.random()))
    ids = [0 if rng.random() < 0.5 else (1 if rng.random() < 0.6 else 2) for _ in range(n)]
    with open(w("ids.u32"), "wb") as f:
        f.write(struct.pack("<%dI" % n, *ids))
    with open(w("mask.u8"), "wb") as f:
        f.write(bytes(0 if rng.random() < 0.2 else rng.randrange(1, 256) for _ in range(n)))

    cases = [
        ["--sets", w("ids.u32"), "--active", "0:0,0:1,1:0,0:2,2:0"],
        ["--sets", w("ids.u32"), "--active", "0:1"],
        ["--sets", w("ids.u32"), "--active", "1:1,2:2", "--mask", w("mask.u8")],
        ["--mask", w("mask.u8")],
        ["--sets", w("ids.u32"), "--active", "2:0"],
    ]
    failures = []
    for k, extra in enumerate(cases):
        digests = {}
        for backend in ("cpu", "glsl"):
            counts, pairs = w("counts_%d_%s.bin" % (k, backend)), w("pairs_%d_%s.bin" % (k, backend))
            cmd = [a.cli, "--radius", "0.05", "--backend", backend, "--counts", counts,
                   "--pairs", pairs, "--order", "sorted"] + extra + [w("points.f64")]
            p = subprocess.run(cmd, capture_output=True, text=True)
            if p.returncode != 0:
                if backend == "glsl" and "EGL" in p.stderr:
                    print("skipped: " + p.stderr.strip())
                    return 0
                failures.append("%s: exit %d: %s" % (" ".join(cmd), p.returncode, p.stderr))
                break
            if backend == "glsl" and '"backend":"glsl"' not in p.stdout:
                failures.append("%s: JSON does not name GLSL: %s" % (" ".join(extra), p.stdout))
            digests[backend] = [hashlib.sha256(open(x, "rb").read()).hexdigest()
                                for x in (counts, pairs)]
            if backend == "glsl":
                print("case %d %s: %s" % (k, " ".join(extra[1::2]), p.stdout.strip()[:80]))
        if len(digests) == 2 and digests["cpu"] != digests["glsl"]:
            failures.append("case %d (%s): glsl wrote different counts or pairs than cpu"
                            % (k, " ".join(extra)))
    for f in failures:
        print("FAIL: " + f)
    return 1 if failures else 0


if __name__ == "__main__":
    sys.exit(main())

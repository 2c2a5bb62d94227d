#!/usr/bin/env python3
"""Skipping on real output: DualSPHysics fluid + boundary (../shared/data).

    python3 bench/bench_dualsphysics.py [--build build] [--data ../shared/data] [--repeat 7]

Reads PartFluid_0060.vtk and PartBound_0060.vtk (legacy VTK, binary
big-endian POINTS), writes them as one .f64 file with a set-id file (0 =
fluid, 1 = boundary), and times sphnb-search with every combination active
against boundary->boundary off and fluid->fluid only (medians; search time
as the tool reports it). Each filtered result is checked against a numpy
brute force applying the same rules. Prints a markdown table; the data are
never copied into the repository.
"""
import argparse
import json
import os
import statistics
import subprocess
import sys
import tempfile

import numpy as np

HERE = os.path.dirname(os.path.abspath(__file__))
ROOT = os.path.dirname(HERE)


def read_points(path):
    with open(path, "rb") as f:
        data = f.read()
    at = data.index(b"POINTS")
    line_end = data.index(b"\n", at)
    _, n, kind = data[at:line_end].split()
    n = int(n)
    dtype = ">f4" if kind == b"float" else ">f8"
    start = line_end + 1
    return np.frombuffer(data, dtype=dtype, count=3 * n, offset=start).reshape(n, 3).astype(np.float64)


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--build", default=os.path.join(ROOT, "build"))
    ap.add_argument("--data", default=os.environ.get("SPHNB_SHARED_DATA", os.path.join(ROOT, "..", "shared", "data")))
    ap.add_argument("--repeat", type=int, default=7)
    a = ap.parse_args()
    folder = os.path.join(a.data, "dualsphysics")
    if not os.path.exists(os.path.join(folder, "PartFluid_0060.vtk")):
        print("bench_dualsphysics: %s has no DualSPHysics frames; skipped" % folder)
        return 0
    fluid = read_points(os.path.join(folder, "PartFluid_0060.vtk"))
    bound = read_points(os.path.join(folder, "PartBound_0060.vtk"))
    p = np.vstack([fluid, bound])
    ids = np.concatenate([np.zeros(len(fluid), "<u4"), np.ones(len(bound), "<u4")])
    r = 0.034641
    d = p[:, None, :] - p[None, :, :]
    near = ((d[..., 0] * d[..., 0] + d[..., 1] * d[..., 1]) + d[..., 2] * d[..., 2]) <= r * r
    np.fill_diagonal(near, False)
    search = os.path.join(a.build, "lib", "sphnb-search")
    rows = []
    with tempfile.TemporaryDirectory() as tmp:
        pts, idf = os.path.join(tmp, "p.f64"), os.path.join(tmp, "ids.u32")
        p.astype("<f8").tofile(pts)
        ids.tofile(idf)
        for name, active in (("everything", None), ("boundary-boundary off", "0:0,0:1,1:0"),
                             ("fluid-fluid only", "0:0")):
            # --backend cpu: with the GLSL backend built, AUTO's first search in a
            # process also probes EGL (~1 ms here), which is not what is measured
            cmd = [search, "--backend", "cpu", "--radius", repr(r), "--threads", "2", "--sets", idf,
                   "--order", "sorted", "--counts", os.path.join(tmp, "c"), "--pairs",
                   os.path.join(tmp, "pp"), pts]
            if active:
                cmd[-1:-1] = ["--active", active]
            secs = []
            for _ in range(a.repeat):
                out = subprocess.run(cmd, capture_output=True, text=True, check=True)
                js = json.loads(out.stdout)
                secs.append(js["seconds"])
            table = np.ones((2, 2), bool)
            if active:
                table[:] = False
                for qc in active.split(","):
                    q, c = map(int, qc.split(":"))
                    table[q, c] = True
            finds = near & table[ids[:, None], ids[None, :]]
            counts = np.fromfile(os.path.join(tmp, "c"), "<u4")
            pairs = np.fromfile(os.path.join(tmp, "pp"), "<u4").reshape(-1, 2)
            exact = np.array_equal(counts, finds.sum(1)) and np.array_equal(pairs, np.argwhere(np.triu(finds | finds.T, 1)))
            rows.append((name, statistics.median(secs), js["pairs"], int(counts.sum()), exact))
    base = rows[0][1]
    print("%d fluid + %d boundary particles (DualSPHysics test_AOR frame 60), r = %g, 2 threads, "
          "medians of %d.\n" % (len(fluid), len(bound), r, a.repeat))
    print("| searched | search s | vs everything | pairs | directed (sum of counts) | exact vs brute force |")
    print("|---|---:|---:|---:|---:|---|")
    for name, s, pairs, directed, exact in rows:
        print("| %s | %.5f | %.2fx | %d | %d | %s |" % (name, s, base / s, pairs, directed, "yes" if exact else "NO"))
    return 0 if all(r[4] for r in rows) else 1


if __name__ == "__main__":
    sys.exit(main())

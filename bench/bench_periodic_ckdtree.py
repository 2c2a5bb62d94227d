#!/usr/bin/env python3
"""Periodic boxes against scipy's cKDTree(boxsize=...) (issue 15), side by side.

    python3 bench/bench_periodic_ckdtree.py [--build build] [--n 1000000] [--repeat 2]
                                            [--threads 2] [--write BENCHMARKS.md]

A uniform fully periodic unit box (~40 neighbours a particle), all pairs:
sphnb-search --pairs (sorted pairs, the search's own time) open and with
--box 0,1,0,1,0,1 --periodic xyz, against cKDTree.query_pairs (build + query,
ndarray output) without and with boxsize=1, interleaved in one run. The goal:
sphnb's periodic search beats cKDTree's periodic one by at least the margin
its open search beats cKDTree's open one. Pair counts are compared.
"""
import argparse
import json
import os
import statistics
import subprocess
import sys
import tempfile
import time

import numpy as np

sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))
from bench_peers import write_section  # noqa: E402  (a BENCHMARKS.md section in place)

HERE = os.path.dirname(os.path.abspath(__file__))
ROOT = os.path.dirname(HERE)
BEGIN, END = "<!-- periodic-ckdtree:begin -->", "<!-- periodic-ckdtree:end -->"


def main():
    ap = argparse.ArgumentParser(description=__doc__,
                                 formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--build", default=os.path.join(ROOT, "build"))
    ap.add_argument("--n", type=int, default=1000000)
    ap.add_argument("--repeat", type=int, default=2)
    ap.add_argument("--threads", type=int, default=2)
    ap.add_argument("--write")
    a = ap.parse_args()
    from scipy.spatial import cKDTree
    cli = os.path.join(os.path.abspath(a.build), "lib", "sphnb-search")
    work = tempfile.mkdtemp(prefix="sphnb_periodic_")
    rng = np.random.default_rng(15)
    p = rng.uniform(0.0, 1.0, (a.n, 3))
    path = os.path.join(work, "box.f64")
    p.astype("<f8").tofile(path)
    r = (40.0 * 3.0 / (4.0 * np.pi * a.n)) ** (1.0 / 3.0)
    times = {k: [] for k in ("sphnb open", "sphnb periodic", "cKDTree open", "cKDTree periodic")}
    pairs = {}

    def sphnb(extra):
        out = subprocess.run([cli, "--threads", str(a.threads), "--radius", repr(r), "--pairs",
                              os.devnull] + extra + [path], capture_output=True, text=True,
                             check=True)
        js = json.loads(out.stdout.strip().splitlines()[-1])
        return js["seconds"], js["pairs"]

    for _ in range(a.repeat):
        for name, extra in (("sphnb open", []),
                            ("sphnb periodic", ["--box", "0,1,0,1,0,1", "--periodic", "xyz"])):
            s, count = sphnb(extra)
            times[name].append(s)
            pairs[name] = count
        for name, box in (("cKDTree open", None), ("cKDTree periodic", 1.0)):
            t0 = time.perf_counter()
            tree = cKDTree(p, boxsize=box)
            found = tree.query_pairs(r, output_type="ndarray")
            times[name].append(time.perf_counter() - t0)
            pairs[name] = len(found)
    med = {k: statistics.median(v) for k, v in times.items()}
    margin_open = med["cKDTree open"] / med["sphnb open"]
    margin_periodic = med["cKDTree periodic"] / med["sphnb periodic"]
    lines = [BEGIN, "",
             "### Periodic box against cKDTree's boxsize (bench/bench_periodic_ckdtree.py, issue 15)",
             "",
             "`python3 bench/bench_periodic_ckdtree.py --n %d --repeat %d --threads %d`: a uniform "
             "unit box, r = %.6g (~40 neighbours), all pairs; sphnb's time is the search its JSON "
             "reports (sorted pairs), cKDTree's build + `query_pairs` (ndarray), medians of %d "
             "interleaved runs on this shared 2-core machine." % (a.n, a.repeat, a.threads, r, a.repeat),
             "",
             "| search | seconds | pairs |", "|---|---:|---:|"]
    for k in times:
        lines.append("| %s | %.3f | %d |" % (k, med[k], pairs[k]))
    lines += ["",
              "cKDTree / sphnb: open %.2fx, periodic %.2fx (goal: periodic >= open); sphnb periodic / "
              "open %.3fx, cKDTree periodic / open %.2fx. Pairs: sphnb and cKDTree agree open (%s) "
              "and periodic (%s)." % (margin_open, margin_periodic,
                                      med["sphnb periodic"] / med["sphnb open"],
                                      med["cKDTree periodic"] / med["cKDTree open"],
                                      "yes" if pairs["sphnb open"] == pairs["cKDTree open"] else "no",
                                      "yes" if pairs["sphnb periodic"] == pairs["cKDTree periodic"]
                                      else "no"),
              "", END]
    text = "\n".join(lines)
    print(text)
    if a.write:
        write_section(a.write, BEGIN, END, text)
    return 0


if __name__ == "__main__":
    sys.exit(main())

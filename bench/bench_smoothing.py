#!/usr/bin/env python3
"""Per-particle smoothing lengths (issue 14), side by side in one run.

    python3 bench/bench_smoothing.py [--build build] [--n 1000000] [--repeat 3]
                                     [--threads 2] [--write BENCHMARKS.md]

The set: data/generate.py blobs (Gaussian clusters over a uniform background),
h_i = the distance to its 32nd nearest neighbour (scipy cKDTree), as float32,
support K = 1: each particle's 32nd neighbour lies exactly at R_i (or one
float32 step beyond), the hard case for exactness. In fresh processes,
interleaved REPEAT times so that machine load hits all alike:
  sphnb gather / symmetric   sphnb-search --smoothing-length (counts; and
                             symmetric with --pairs, in the order found and
                             sorted; gather with --pairs, its ordered pairs
                             by i then j, which are its lists), the search's
                             own time;
  sphnb fixed r              --radius r with r chosen (bisection) so that the
                             mean count equals gather's / symmetric's: the
                             fixed-radius search at the same mean neighbours
                             (counts; at symmetric's, also with --pairs);
  sphnb periodic box         gather counts and symmetric pairs in a box of
                             the set's bounds (widened by 1e-6), periodic on
                             every axis: against the open search;
  sphnb constant h           every h the median h: --smoothing-length against
                             --radius K h (the cost of the layer when h is
                             constant);
  TreeNSearch                its variable-radius mode (treensearch_bench
                             --radii, its first run(): a fresh search, lists),
                             gather and --symmetric, and at the fixed r;
  cKDTree                    query_ball_point(r=R, return_length=True), once
                             (build + query), exact gather counts of its own;
  uniform cloud              the same number of points uniform in the unit
                             cube (numpy, seed 14), h from the 32nd neighbour
                             (about 2.5x: two levels) and h within 1.3x (one
                             level): gather counts against the fixed radius
                             at the same mean count, as for the blobs.
Counts are compared with sphnb's (the library is checked against a brute force
in tests/c/test_smoothing.c). --write replaces the smoothing section of
BENCHMARKS.md.
"""
import argparse
import os
import statistics
import subprocess
import sys
import tempfile
import time

import numpy as np

sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))
from bench_peers import run, write_section  # noqa: E402  (a process's JSON line and wall time; a BENCHMARKS.md section)

HERE = os.path.dirname(os.path.abspath(__file__))
ROOT = os.path.dirname(HERE)
BEGIN, END = "<!-- smoothing-benchmark:begin -->", "<!-- smoothing-benchmark:end -->"


def main():
    ap = argparse.ArgumentParser(description=__doc__,
                                 formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--build", default=os.path.join(ROOT, "build"))
    ap.add_argument("--n", type=int, default=1000000)
    ap.add_argument("--repeat", type=int, default=3)
    ap.add_argument("--threads", type=int, default=2)
    ap.add_argument("--write")
    a = ap.parse_args()
    b = os.path.abspath(a.build)
    cli = os.path.join(b, "lib", "sphnb-search")
    tns = os.path.join(b, "bench", "treensearch_bench")
    have_tns = os.path.exists(tns)
    t = str(a.threads)
    from scipy.spatial import cKDTree

    work = tempfile.mkdtemp(prefix="sphnb_smoothing_")
    w = lambda name: os.path.join(work, name)
    subprocess.run([sys.executable, os.path.join(ROOT, "data", "generate.py"), "blobs", str(a.n),
                    w("p.f32")], check=True, capture_output=True)
    p = np.fromfile(w("p.f32"), "<f4").reshape(-1, 3).astype(np.float64)
    dist, _ = cKDTree(p).query(p, k=33, workers=a.threads)
    h = dist[:, 32].astype("<f4")
    h.tofile(w("h.f32"))
    hc = np.full(a.n, np.median(h), "<f4")
    hc.tofile(w("hc.f32"))
    R = h.astype(np.float64)

    def sphnb(extra, out="c.u32", points="p.f32"):
        js, wall = run([cli, "--threads", t, "--counts", w(out)] + extra + [w(points)])
        return js, wall

    def smoothing(definition, hfile="h.f32", extra=()):
        return sphnb(["--smoothing-length", w(hfile), "--support", "1", "--definition", definition]
                     + list(extra), out="c_%s.u32" % definition)

    def same_mean_radius(target, radii, points="p.f32"):
        """The fixed radius (bisection) whose mean count is target's."""
        lo, hi = float(np.min(radii)), float(np.max(radii))
        for _ in range(18):
            mid = (lo * hi) ** 0.5
            m = sphnb(["--radius", repr(mid)], points=points)[0]["mean_count"]
            lo, hi = (mid, hi) if m < target else (lo, mid)
        return (lo * hi) ** 0.5

    # fixed radii with the same mean count as gather / symmetric
    means = {d: smoothing(d)[0]["mean_count"] for d in ("gather", "symmetric")}
    fixed_r = {d: same_mean_radius(target, R) for d, target in means.items()}
    # the uniform cloud: h from the 32nd neighbour, and h within 1.3x
    u = np.random.default_rng(14).random((a.n, 3)).astype("<f4")
    u.tofile(w("u.f32"))
    ud, _ = cKDTree(u.astype(np.float64)).query(u.astype(np.float64), k=33, workers=a.threads)
    uh = ud[:, 32].astype("<f4")
    uh.tofile(w("uh.f32"))
    un = (np.median(uh) * (1.0 + 0.3 * np.random.default_rng(15).random(a.n))).astype("<f4")
    un.tofile(w("un.f32"))

    def uniform(extra, out="cu.u32"):
        return sphnb(extra, out=out, points="u.f32")

    def uniform_h(hfile):
        return uniform(["--smoothing-length", w(hfile), "--support", "1", "--definition",
                        "gather"], out="cu_%s.u32" % hfile)

    uniform_r = {hfile: same_mean_radius(uniform_h(hfile)[0]["mean_count"], hv, points="u.f32")
                 for hfile, hv in (("uh.f32", uh), ("un.f32", un))}
    rc = float(hc[0])
    lo3, hi3 = p.min(axis=0) - 1e-6, p.max(axis=0) + 1e-6
    box = ["--box", ",".join("%.9g,%.9g" % (lo3[k], hi3[k]) for k in range(3)),
           "--periodic", "xyz"]

    rows = {}
    def add(name, seconds, wall=None):
        rows.setdefault(name, {"s": [], "wall": []})["s"].append(seconds)
        if wall is not None:
            rows[name]["wall"].append(wall)

    def both(k, first, second):
        """Two runs compared in a ratio, one after the other, in turns first
        on even repeats and second first on odd ones (a run can pay for
        the one before it: page cache, memory compaction)."""
        for run_one in ((first, second) if k % 2 == 0 else (second, first)):
            name, (js, wall) = run_one()
            add(name, js["seconds"], wall)

    exact = {}
    for k in range(a.repeat):
        for d in ("gather", "symmetric"):
            both(k, lambda: ("sphnb %s (counts)" % d, smoothing(d)),
                 lambda: ("sphnb fixed r, %s's mean count" % d,
                          sphnb(["--radius", repr(fixed_r[d])])))
            exact[d] = np.fromfile(w("c_%s.u32" % d), "<u4")
        both(k, lambda: ("sphnb symmetric (counts + pairs in the order found, the default)",
                         smoothing("symmetric", extra=["--pairs", w("pairs.u32")])),
             lambda: ("sphnb fixed r, symmetric's mean count (counts + pairs)",
                      sphnb(["--radius", repr(fixed_r["symmetric"]), "--pairs", w("pairs.u32")])))
        js, wall = smoothing("gather", extra=box)
        add("sphnb gather (counts), periodic box", js["seconds"], wall)
        js, wall = smoothing("symmetric", extra=box + ["--pairs", w("pairs.u32")])
        add("sphnb symmetric (counts + pairs), periodic box", js["seconds"], wall)
        js, wall = smoothing("symmetric", extra=["--pairs", w("pairs.u32"), "--order", "sorted"])
        add("sphnb symmetric (counts + sorted pairs)", js["seconds"], wall)
        pairs_sym = js["pairs"]
        js, wall = smoothing("gather", extra=["--pairs", w("pairs.u32")])
        add("sphnb gather (counts + ordered pairs by i then j: the lists)", js["seconds"], wall)
        both(k, lambda: ("sphnb constant h (symmetric)", smoothing("symmetric", hfile="hc.f32")),
             lambda: ("sphnb --radius K h (same)", sphnb(["--radius", repr(rc)])))
        for hfile, what in (("uh.f32", "h from the 32nd neighbour"), ("un.f32", "h within 1.3x")):
            both(k, lambda: ("sphnb gather (counts), uniform cloud, %s" % what, uniform_h(hfile)),
                 lambda: ("sphnb fixed r, uniform cloud, the same mean count as %s" % what,
                          uniform(["--radius", repr(uniform_r[hfile])])))
        if have_tns:
            for d, flag in (("gather", []), ("symmetric", ["--symmetric"])):
                js, wall = run([tns, "--radii", w("h.f32"), "--threads", t, "--repeat", "1",
                                "--counts-out", w("tns_%s.u32" % d)] + flag + [w("p.f32")])
                add("TreeNSearch per-point radii, %s" % d, js["first_seconds"], wall)
            js, wall = run([tns, "--radius", repr(fixed_r["symmetric"]), "--threads", t,
                            "--repeat", "1", w("p.f32")])
            add("TreeNSearch fixed r (symmetric's mean count)", js["first_seconds"], wall)

    t0 = time.perf_counter()
    tree = cKDTree(p)
    t1 = time.perf_counter()
    kd_counts = tree.query_ball_point(p, r=R, return_length=True, workers=a.threads) - 1
    t2 = time.perf_counter()
    add("cKDTree query_ball_point, gather (build + query)", t2 - t0)

    med = {name: statistics.median(v["s"]) for name, v in rows.items()}
    wall = {name: statistics.median(v["wall"]) for name, v in rows.items() if v["wall"]}
    errors = {}
    if have_tns:
        for d in ("gather", "symmetric"):
            c = np.fromfile(w("tns_%s.u32" % d), "<u4")
            errors["TreeNSearch per-point radii, %s" % d] = (
                int((c != exact[d]).sum()), int(np.abs(c.astype(np.int64) - exact[d]).sum()))
    errors["cKDTree query_ball_point, gather (build + query)"] = (
        int((kd_counts != exact["gather"]).sum()),
        int(np.abs(kd_counts.astype(np.int64) - exact["gather"]).sum()))

    def ratio(x, y):
        return med[x] / med[y] if x in med and y in med and med[y] > 0 else float("nan")

    def paired(x, y):
        """ratio() and, as the machine is shared, the range of the ratios of
        each repeat's two runs (run one after the other)."""
        per = [u / v for u, v in zip(rows.get(x, {"s": []})["s"], rows.get(y, {"s": []})["s"])
               if v > 0]
        if len(per) < 2:
            return "%.2fx" % ratio(x, y)
        return "%.2fx (%.2f-%.2fx in the repeats)" % (ratio(x, y), min(per), max(per))

    lines = [BEGIN, "",
             "### Per-particle smoothing lengths (issue 14)", "",
             "`python3 bench/bench_smoothing.py --n %d --repeat %d --threads %s` (this machine, %s "
             "cores, shared). Set: blobs, h = distance to the 32nd nearest neighbour as float32 "
             "(%.4g .. %.4g, %.0fx), K = 1; gather mean %.2f, symmetric mean %.2f neighbours, %d "
             "symmetric pairs. Fixed radii with the same mean count: %.6g (gather), %.6g "
             "(symmetric). Medians of %d interleaved fresh processes (each ratio's two runs one after the other, in turns which first); sphnb's time is the search "
             "its JSON reports, TreeNSearch's its first `run()` (a fresh search, as sphnb's)."
             % (a.n, a.repeat, t, os.cpu_count(), float(R.min()), float(R.max()),
                float(R.max() / R.min()), means["gather"], means["symmetric"], pairs_sym,
                fixed_r["gather"], fixed_r["symmetric"], a.repeat),
             "",
             "| search | seconds | process wall | particles with a wrong count | count error (sum) |",
             "|---|---:|---:|---:|---:|"]
    for name in rows:
        e = errors.get(name)
        lines.append("| %s | %.3f | %s | %s | %s |" % (
            name, med[name], "%.3f" % wall[name] if name in wall else "",
            e[0] if e else ("0 (exact)" if name.startswith("sphnb") else ""),
            e[1] if e else ""))
    lines += ["",
              "Ratios (the issue's goals):",
              "- TreeNSearch per-point radii / sphnb: gather %.2fx, symmetric %.2fx (goal >= 5x)"
              % (ratio("TreeNSearch per-point radii, gather", "sphnb gather (counts)"),
                 ratio("TreeNSearch per-point radii, symmetric", "sphnb symmetric (counts)")),
              "- sphnb with h / sphnb fixed r at the same mean count: gather %s, symmetric %s "
              "(goal <= 1.5x)"
              % (paired("sphnb gather (counts)", "sphnb fixed r, gather's mean count"),
                 paired("sphnb symmetric (counts)", "sphnb fixed r, symmetric's mean count")),
              "- the same for symmetric counts + pairs in the order found: %s"
              % paired("sphnb symmetric (counts + pairs in the order found, the default)",
                       "sphnb fixed r, symmetric's mean count (counts + pairs)"),
              "- the same for gather counts on the uniform cloud: h from the 32nd neighbour "
              "(%.4g .. %.4g, %.1fx) %s, h within 1.3x (one level) %s"
              % (float(uh.min()), float(uh.max()), float(uh.max() / uh.min()),
                 paired("sphnb gather (counts), uniform cloud, h from the 32nd neighbour",
                        "sphnb fixed r, uniform cloud, the same mean count as h from the 32nd "
                        "neighbour"),
                 paired("sphnb gather (counts), uniform cloud, h within 1.3x",
                        "sphnb fixed r, uniform cloud, the same mean count as h within 1.3x")),
              "- TreeNSearch per-point radii gather (its lists) / sphnb gather with its lists as "
              "ordered pairs: %.2fx"
              % ratio("TreeNSearch per-point radii, gather",
                      "sphnb gather (counts + ordered pairs by i then j: the lists)"),
              "- periodic box / open: gather counts %.2fx, symmetric counts + pairs %.2fx"
              % (ratio("sphnb gather (counts), periodic box", "sphnb gather (counts)"),
                 ratio("sphnb symmetric (counts + pairs), periodic box",
                       "sphnb symmetric (counts + pairs in the order found, the default)")),
              "- sphnb constant h / sphnb --radius K h: %s (goal: no slower)"
              % paired("sphnb constant h (symmetric)", "sphnb --radius K h (same)"),
              "- cKDTree gather / sphnb gather: %.2fx"
              % ratio("cKDTree query_ball_point, gather (build + query)", "sphnb gather (counts)"),
              "", END]
    text = "\n".join(lines)
    print(text)
    if a.write:
        write_section(a.write, BEGIN, END, text)


if __name__ == "__main__":
    main()

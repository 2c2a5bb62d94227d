#!/usr/bin/env python3
"""CPU backend benchmark: sphnb-search against a plain float grid, side by side.

    python3 bench/bench_cpu.py [--build build] [--sizes 100000,1000000,4000000]
                               [--repeat 5] [--write BENCHMARKS.md]

For each dataset (made by data/generate.py: by default a jittered dam-break
block, spacing 0.01, r = 0.02) it runs, interleaved so that machine load
hits all alike, REPEAT times each:
  - sphnb-search --threads 2, counts only;
  - sphnb-search --threads 2 and --threads 1, all pairs (--pairs /dev/null),
    --order sorted and --order any (the default grid order);
  - bench/sphnb_bench --warmup: the same searches repeated on a warm context
    (what a solver searching every step sees; search time only), sorted, in
    any order, and in any order to a pair sink (the one-pass path);
  - bench/plain_grid: single-threaded float grid with counting sort (the usual
    hand-written search; d2 < r2 in float).
It reports medians of the search time (as each program reports it) and of
the whole process, the ratios against the plain grid, and the pairs each
found. With --write, the table replaces the CPU section of BENCHMARKS.md.
"""
import argparse
import json
import os
import platform
import statistics
import subprocess
import sys
import tempfile
import time

HERE = os.path.dirname(os.path.abspath(__file__))
ROOT = os.path.dirname(HERE)
BEGIN, END = "<!-- cpu-benchmark:begin -->", "<!-- cpu-benchmark:end -->"


def run_json(cmd):
    t0 = time.perf_counter()
    out = subprocess.run(cmd, capture_output=True, text=True)
    wall = time.perf_counter() - t0
    if out.returncode != 0:
        sys.exit("benchmark command failed: %s\n%s" % (" ".join(cmd), out.stderr))
    return json.loads(out.stdout.strip().splitlines()[-1]), wall


def machine():
    cpu = "unknown CPU"
    try:
        with open("/proc/cpuinfo") as f:
            for line in f:
                if line.startswith("model name"):
                    cpu = line.split(":", 1)[1].strip()
                    break
    except OSError:
        pass
    return "%s, %d logical CPUs, %s" % (cpu, os.cpu_count() or 0, platform.platform())


def main():
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--build", default=os.path.join(ROOT, "build"))
    ap.add_argument("--sizes", default="100000,1000000,4000000")
    # blobs at r = 0.02 hold ~8,500 neighbours a particle (4e9 pairs at 1M):
    # not an SPH setting; run_benchmarks.py measures them at r = 0.003
    ap.add_argument("--kinds", default="damBreak")
    ap.add_argument("--repeat", type=int, default=5)
    ap.add_argument("--radius", type=float, default=0.02)
    ap.add_argument("--write", help="replace the CPU section of this markdown file")
    a = ap.parse_args()
    search = os.path.join(a.build, "lib", "sphnb-search")
    plain = os.path.join(a.build, "bench", "plain_grid")
    bench = os.path.join(a.build, "bench", "sphnb_bench")
    for exe in (search, plain, bench):
        if not os.access(exe, os.X_OK):
            sys.exit("missing %s: build first (cmake --build %s)" % (exe, a.build))
    rows = []
    with tempfile.TemporaryDirectory() as tmp:
        for kind in a.kinds.split(","):
            for n in (int(s) for s in a.sizes.split(",")):
                path = os.path.join(tmp, "%s_%d.f32" % (kind, n))
                subprocess.run([sys.executable, os.path.join(ROOT, "data", "generate.py"), kind, str(n), path],
                               check=True, capture_output=True)
                runs = {
                    "sphnb counts, 2 threads": [search, "--backend", "cpu", "--radius", repr(a.radius), "--threads", "2", path],
                    "sphnb pairs, 2 threads": [search, "--backend", "cpu", "--radius", repr(a.radius), "--threads", "2",
                                               "--order", "sorted", "--pairs", "/dev/null", path],
                    "sphnb pairs, 1 thread": [search, "--backend", "cpu", "--radius", repr(a.radius), "--threads", "1",
                                              "--order", "sorted", "--pairs", "/dev/null", path],
                    "sphnb pairs --order any, 2 threads": [search, "--backend", "cpu", "--radius", repr(a.radius), "--threads", "2",
                                                           "--order", "any", "--pairs", "/dev/null", path],
                    "sphnb pairs --order any, 1 thread": [search, "--backend", "cpu", "--radius", repr(a.radius), "--threads", "1",
                                                          "--order", "any", "--pairs", "/dev/null", path],
                    "sphnb pairs, 2 threads, warm context": [bench, "--radius", repr(a.radius), "--threads", "2",
                                                             "--warmup", "--sorted", path],
                    "sphnb pairs any order, 2 threads, warm context": [
                        bench, "--radius", repr(a.radius), "--threads", "2", "--warmup", "--any-order", path],
                    "sphnb pairs any order to a sink, 2 threads, warm context": [
                        bench, "--radius", repr(a.radius), "--threads", "2", "--warmup", "--any-order", "--sink",
                        path],
                    "plain float grid, 1 thread": [plain, repr(a.radius), path],
                }
                results = {k: ([], [], None) for k in runs}
                warm = [k for k in runs if "warm" in k]  # no process time: the search alone
                for _ in range(a.repeat):
                    for name, cmd in runs.items():
                        js, wall = run_json(cmd)
                        results[name][0].append(js["seconds"])
                        results[name][1].append(wall)
                        results[name] = (results[name][0], results[name][1], js["pairs"])
                base = statistics.median(results["plain float grid, 1 thread"][0])
                base_wall = statistics.median(results["plain float grid, 1 thread"][1])
                exact = results["sphnb pairs, 2 threads"][2]
                for name, (secs, walls, pairs) in results.items():
                    s, w = statistics.median(secs), statistics.median(walls)
                    if name in warm:
                        w = float("nan")
                    rows.append((kind, n, name, s, min(secs), w, base / s, base_wall / w, pairs,
                                 exact - pairs))
    try:
        commit = subprocess.run(["git", "-C", ROOT, "rev-parse", "--short", "HEAD"], capture_output=True,
                                text=True).stdout.strip() or "unknown"
    except OSError:
        commit = "unknown"
    lines = [
        "Run of %s UTC at sphnb commit `%s`, load average %.2f at the end (a shared box: absolute times move "
        "by tens of percent between runs; compare within this table)." % (
            time.strftime("%Y-%m-%d %H:%M", time.gmtime()), commit, os.getloadavg()[0]),
        "",
        "Machine: %s. Radius %g; data from `data/generate.py` (damBreak: jittered lattice, spacing 0.01, "
        "jitter +-0.1 spacing; blobs: Gaussian clusters over a uniform background). Medians of %d interleaved "
        "runs; search = the time the program reports for the search, process = the whole process "
        "(reading the file, writing pairs to /dev/null). Ratios are plain-grid time / this time, from the same run."
        % (machine(), a.radius, a.repeat),
        "",
        "| data | N | program | search s | search s (min) | process s | search speed-up | process speed-up | pairs | pairs missed |",
        "|---|---:|---|---:|---:|---:|---:|---:|---:|---:|",
    ]
    for kind, n, name, s, smin, w, rs, rw, pairs, missed in rows:
        proc = "-" if w != w else "%.3f" % w
        proc_up = "-" if w != w else "%.2fx" % rw
        lines.append("| %s | %d | %s | %.4f | %.4f | %s | %.2fx | %s | %d | %d |"
                     % (kind, n, name, s, smin, proc, rs, proc_up, pairs, missed))
    # The foundation issue's targets, read off this run's own rows (1M).
    by = {(k, n, name): (s, smin, w, rw) for k, n, name, s, smin, w, rs, rw, _, _ in rows}
    def row(name):
        return by.get(("damBreak", 1000000, name))
    if row("plain float grid, 1 thread"):
        lines += ["", "Targets at N = 1M (damBreak): all pairs in <= 0.10 s of search on 2 threads, and a whole "
                  "`sphnb-search` process at least 2x faster than the plain grid. In this run:", ""]
        for name in ("sphnb pairs any order to a sink, 2 threads, warm context",
                     "sphnb pairs any order, 2 threads, warm context",
                     "sphnb pairs, 2 threads, warm context",
                     "sphnb pairs --order any, 2 threads",
                     "sphnb pairs, 2 threads"):
            r = row(name)
            if not r:
                continue
            s, smin, w, rw = r
            verdict = "met" if s <= 0.10 else ("met by the fastest run only" if smin <= 0.10 else "not met")
            text = "- %s: search %.3f s median (%.3f s fastest): %s" % (name, s, smin, verdict)
            if w == w:
                text += "; whole process %.2fx faster than the plain grid: %s" % (rw, "met" if rw >= 2 else "not met")
            lines.append(text)
    lines += ["", "Command: `python3 bench/bench_cpu.py --build %s --sizes %s --kinds %s --repeat %d`"
              % (os.path.relpath(a.build, ROOT), a.sizes, a.kinds, a.repeat)]
    table = "\n".join(lines)
    print(table)
    if a.write:
        text = open(a.write).read() if os.path.exists(a.write) else "# Benchmarks\n\n%s\n%s\n" % (BEGIN, END)
        if BEGIN not in text:
            text += "\n## CPU backend\n\n%s\n%s\n" % (BEGIN, END)
        head, rest = text.split(BEGIN, 1)
        _, tail = rest.split(END, 1)
        open(a.write, "w").write(head + BEGIN + "\n" + table + "\n" + END + tail)


if __name__ == "__main__":
    main()

#!/usr/bin/env python3
"""sphnb against TreeNSearch and CompactNSearch, side by side in one run.

    python3 bench/bench_peers.py [--build build] [--sizes 1000000] [--repeat 3]
                                 [--threads 2] [--write BENCHMARKS.md]

Needs the peer programs, built with -DSPHNB_PEERS_DIR=DIR (bench/CMakeLists.txt
says how to get their sources; none of their code is in this repository).
For each dataset of data/generate.py (damBreak: a jittered lattice in lattice
order, r = 0.02; blobs: Gaussian clusters in random order, r = 0.003) it runs,
in fresh processes, interleaved REPEAT times so that machine load hits all
alike:
  sphnb default   sphnb-search --pairs (the README's call: pairs in the
                  default grid order): the search as it reports it, and the
                  whole process;
  sphnb sorted    the same with --order sorted (pairs by i then j);
  sphnb counts    --counts only;
  sphnb warm      sphnb_bench --warmup: a repeated search on a warm context,
                  sorted pairs and per-particle lists in the default order;
  plain grid      bench/plain_grid, the single-threaded float grid (process);
  TreeNSearch     first run() of a fresh object, repeat run(), and repeat
                  run() after its own z-sort (lists, both directions);
  CompactNSearch  the same (find_neighbors, z_sort).
Every program's counts and pairs from the first round are compared with
sphnb's exact answer by bench/compare_result. The table gives medians and the
ratios the core issue asks for. --write replaces the peers section of
BENCHMARKS.md.
"""
import argparse
import json
import os
import statistics
import subprocess
import sys
import tempfile
import time

HERE = os.path.dirname(os.path.abspath(__file__))
ROOT = os.path.dirname(HERE)
BEGIN, END = "<!-- peers-benchmark:begin -->", "<!-- peers-benchmark:end -->"
RADIUS = {"damBreak": 0.02, "blobs": 0.003}


def run(cmd):
    t0 = time.perf_counter()
    p = subprocess.run(cmd, capture_output=True, text=True)
    wall = time.perf_counter() - t0
    if p.returncode != 0:
        sys.exit("failed: %s\n%s" % (" ".join(cmd), p.stderr[-2000:]))
    return json.loads(p.stdout.strip().splitlines()[-1]), wall


def error_of(compare, ref, counts, pairs):
    out = subprocess.run([compare, ref[0], counts, ref[1], pairs], capture_output=True,
                         text=True, check=True).stdout
    e = json.loads(out.strip().splitlines()[-1])
    return e["missed_pairs"], e["extra_pairs"], e["wrong_count_particles"]


def main():
    ap = argparse.ArgumentParser(description=__doc__,
                                 formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--build", default=os.path.join(ROOT, "build"))
    ap.add_argument("--sizes", default="1000000")
    ap.add_argument("--kinds", default="damBreak,blobs")
    ap.add_argument("--repeat", type=int, default=3)
    ap.add_argument("--threads", type=int, default=2)
    ap.add_argument("--write")
    a = ap.parse_args()
    b = os.path.abspath(a.build)
    cli = os.path.join(b, "lib", "sphnb-search")
    bench = os.path.join(b, "bench", "sphnb_bench")
    plain = os.path.join(b, "bench", "plain_grid")
    compare = os.path.join(b, "bench", "compare_result")
    peers = {name: os.path.join(b, "bench", prog) for name, prog in
             (("TreeNSearch", "treensearch_bench"), ("CompactNSearch", "compactnsearch_bench"))}
    missing = [p for p in [cli, bench, plain, compare] + list(peers.values())
               if not os.path.exists(p)]
    if missing:
        sys.exit("not built: %s (configure with -DSPHNB_PEERS_DIR=DIR)" % ", ".join(missing))
    t = str(a.threads)
    tmp = tempfile.mkdtemp(prefix="sphnb_peers_")
    rows = []
    for kind in a.kinds.split(","):
        for n in (int(s) for s in a.sizes.split(",")):
            r = RADIUS[kind]
            data = os.path.join(tmp, "%s_%d.f32" % (kind, n))
            subprocess.run([sys.executable, os.path.join(ROOT, "data", "generate.py"), kind,
                            str(n), data], check=True, capture_output=True)
            ref = (os.path.join(tmp, "ref.counts"), os.path.join(tmp, "ref.pairs"))
            out_c, out_p = os.path.join(tmp, "t.counts"), os.path.join(tmp, "t.pairs")
            run([cli, "--radius", str(r), "--threads", t, "--counts", ref[0], "--pairs", ref[1],
                 "--order", "sorted", data])  # compare_result reads sorted files
            times = {}

            def add(key, value):
                times.setdefault(key, []).append(value)

            errors = {}
            for rnd in range(a.repeat):
                first = rnd == 0
                j, wall = run([cli, "--radius", str(r), "--threads", t, "--pairs", "/dev/null",
                               data])
                add("sphnb default", j["seconds"]); add("sphnb default process", wall)
                pairs = j["pairs"]; mean = j["mean_count"]
                j, wall = run([cli, "--radius", str(r), "--threads", t, "--order", "sorted",
                               "--pairs", "/dev/null", data])
                add("sphnb sorted", j["seconds"]); add("sphnb sorted process", wall)
                j, wall = run([cli, "--radius", str(r), "--threads", t, "--counts", "/dev/null",
                               data])
                add("sphnb counts", j["seconds"])
                j, _ = run([bench, "--radius", str(r), "--threads", t, "--warmup", "--sorted",
                            data])
                add("sphnb warm sorted", j["seconds"])
                j, _ = run([bench, "--radius", str(r), "--threads", t, "--warmup", "--what",
                            "lists", data])
                add("sphnb warm lists", j["seconds"])
                _, wall = run([plain, str(r), data])
                add("plain grid process", wall)
                for name, prog in peers.items():
                    cmd = [prog, "--radius", str(r), "--threads", t, "--repeat", "3"]
                    if first:
                        cmd += ["--counts-out", out_c, "--pairs-out", out_p]
                    j, _ = run(cmd + [data])
                    add(name + " first", j["first_seconds"])
                    add(name + " repeat", j["repeat_seconds"])
                    add(name + " zsorted repeat", j["zsorted_repeat_seconds"])
                    if first:
                        errors[name] = error_of(compare, ref, out_c, out_p)
            med = {k: statistics.median(v) for k, v in times.items()}
            rows.append(dict(kind=kind, n=n, r=r, pairs=pairs, mean=mean, med=med,
                             errors=errors))
            for f in (data, out_c, out_p) + ref:
                if os.path.exists(f):
                    os.remove(f)
            print("%s %d done" % (kind, n), file=sys.stderr)
    text = report(rows, a)
    print(text)
    if a.write:
        write_section(a.write, BEGIN, END, text)


def write_section(path, begin, end, text):
    """Puts `text` (which starts with `begin` and ends with `end`) in place of
    that marked section of the Markdown file `path`, or appends it."""
    doc = open(path).read() if os.path.exists(path) else ""
    if begin in doc and end in doc:
        doc = doc[:doc.index(begin)] + text + doc[doc.index(end) + len(end):]
    else:
        doc = doc.rstrip("\n") + "\n\n" + text + "\n"
    with open(path, "w") as f:
        f.write(doc)


def report(rows, a):
    commit = subprocess.run(["git", "-C", ROOT, "rev-parse", "--short", "HEAD"],
                            capture_output=True, text=True).stdout.strip()
    load = os.getloadavg()
    L = [BEGIN, "## sphnb against TreeNSearch and CompactNSearch (bench/bench_peers.py)", "",
         "Commit %s, %s UTC, %d threads, medians of %d interleaved rounds of fresh processes, "
         "load average %.1f / %.1f / %.1f on %d logical CPUs (shared: compare ratios, not "
         "seconds). Command: `python3 bench/bench_peers.py --sizes %s --repeat %d --threads %d "
         "--write BENCHMARKS.md` with the peers built by `-DSPHNB_PEERS_DIR`. Search seconds as "
         "each program reports them; *process* is the whole command's wall time. Errors: pairs "
         "missed / extra against sphnb's exact answer (double brute-force definition, "
         "`|xi - xj| <= r`)." % (commit, time.strftime("%Y-%m-%d %H:%M", time.gmtime()),
                                 a.threads, a.repeat, load[0], load[1], load[2],
                                 os.cpu_count() or 0, a.sizes, a.repeat, a.threads), ""]
    L += ["| dataset | N | r | pairs | sphnb default (grid order) | sorted | counts | "
          "warm sorted | warm lists (grid order) | TreeNSearch first / repeat / z-sorted | CompactNSearch first / "
          "repeat / z-sorted | TreeNSearch missed/extra | CompactNSearch missed/extra |",
          "|---|---:|---:|---:|---:|---:|---:|---:|---:|---:|---:|---:|---:|"]
    for row in rows:
        m, e = row["med"], row["errors"]
        L.append("| %s | %d | %g | %d | %.3f | %.3f | %.3f | %.3f | %.3f | %.3f / %.3f / %.3f | "
                 "%.3f / %.3f / %.3f | %d / %d | %d / %d |" % (
                     row["kind"], row["n"], row["r"], row["pairs"], m["sphnb default"],
                     m["sphnb sorted"], m["sphnb counts"], m["sphnb warm sorted"],
                     m["sphnb warm lists"], m["TreeNSearch first"], m["TreeNSearch repeat"],
                     m["TreeNSearch zsorted repeat"], m["CompactNSearch first"],
                     m["CompactNSearch repeat"], m["CompactNSearch zsorted repeat"],
                     e["TreeNSearch"][0], e["TreeNSearch"][1], e["CompactNSearch"][0],
                     e["CompactNSearch"][1]))
    L += ["", "The core issue's targets, read off the rows above (>= or <= the target: met):", "",
          "| dataset | TreeNSearch first / sphnb default (>= 2) | plain grid process / sphnb "
          "--pairs process (>= 2) | sorted / default order (the default is the grid order; "
          "sorted is the option) | sphnb warm lists / TreeNSearch "
          "z-sorted repeat (<= 1) |", "|---|---:|---:|---:|---:|"]
    for row in rows:
        m = row["med"]
        L.append("| %s %d | %.2fx | %.2fx | %.2fx | %.2fx |" % (
            row["kind"], row["n"], m["TreeNSearch first"] / m["sphnb default"],
            m["plain grid process"] / m["sphnb default process"],
            m["sphnb sorted"] / m["sphnb default"],
            m["sphnb warm lists"] / m["TreeNSearch zsorted repeat"]))
    L.append(END)
    return "\n".join(L)


if __name__ == "__main__":
    main()

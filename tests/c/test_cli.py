#!/usr/bin/env python3
"""Tests of the sphnb-search CLI, driven by ctest (Python 3 standard library only).

    test_cli.py --cli PATH/sphnb-search --work DIR CASE

CASE is one of: text_input raw_input outputs json errors usage_errors order periodic.
Every output is compared with a brute force in Python floats (IEEE double,
no fused multiply-add): dx = xi - xj ..., d2 = dx*dx + dy*dy + dz*dz,
neighbour iff d2 <= r*r, i != j. Exit status 0 = pass, 1 = fail.
"""
import argparse
import json
import math
import os
import random
import struct
import subprocess
import sys

CLI = None
WORK = None


class Failure(Exception):
    pass


def check(cond, msg):
    if not cond:
        raise Failure(msg)


# ---- brute force ----

def brute_force(points, r):
    """Counts and sorted pairs (i < j) of the neighbour definition."""
    n = len(points)
    r2 = r * r
    counts = [0] * n
    pairs = []
    for i in range(n):
        xi, yi, zi = points[i]
        for j in range(i + 1, n):
            xj, yj, zj = points[j]
            dx = xi - xj
            dy = yi - yj
            dz = zi - zj
            if dx * dx + dy * dy + dz * dz <= r2:
                counts[i] += 1
                counts[j] += 1
                pairs.append((i, j))
    return counts, pairs


def sweep_pairs(points, r):
    """brute_force's pairs, for thousands of points: sorted by x, a row
    stops once dx * dx > r * r (adding squares never lowers the sum)."""
    r2 = r * r
    by_x = sorted(range(len(points)), key=lambda i: points[i][0])
    pairs = []
    for a, i in enumerate(by_x):
        xi, yi, zi = points[i]
        for j in by_x[a + 1:]:
            xj, yj, zj = points[j]
            dx = xi - xj
            if dx * dx > r2:
                break
            dy = yi - yj
            dz = zi - zj
            if dx * dx + dy * dy + dz * dz <= r2:
                pairs.append((i, j) if i < j else (j, i))
    return sorted(pairs)


def to_f32(v):
    return struct.unpack("<f", struct.pack("<f", v))[0]


def sample_points(seed, n_random=300):
    """A 6^3 lattice of spacing 0.1 (ties at r = 0.1), random points, a
    coincident pair, an outlier."""
    rng = random.Random(seed)
    pts = [(0.1 * i, 0.1 * j, 0.1 * k) for i in range(6) for j in range(6) for k in range(6)]
    pts += [(rng.random() * 0.6, rng.random() * 0.6, rng.random() * 0.6) for _ in range(n_random)]
    pts += [(0.25, 0.25, 0.25), (0.25, 0.25, 0.25), (1e6, -3.0, 2.0)]
    return pts


# ---- running the CLI ----

def run(args, stdin=None):
    p = subprocess.run([CLI] + args, input=stdin, stdout=subprocess.PIPE, stderr=subprocess.PIPE,
                       timeout=60)
    return p.returncode, p.stdout.decode("utf-8", "replace"), p.stderr.decode("utf-8", "replace")


def path(name):
    return os.path.join(WORK, name)


def write_text(name, text):
    with open(path(name), "w") as f:
        f.write(text)
    return path(name)


def write_raw(name, points, fmt):
    with open(path(name), "wb") as f:
        for p in points:
            f.write(struct.pack("<3" + fmt, *p))
    return path(name)


def read_u32(name):
    with open(name, "rb") as f:
        data = f.read()
    check(len(data) % 4 == 0, "%s: %d bytes is not a whole number of uint32" % (name, len(data)))
    return list(struct.unpack("<%dI" % (len(data) // 4), data))


def search_ok(input_path, r, points, extra=(), label=""):
    """Runs with --counts and --pairs; checks files and JSON against brute force."""
    counts_path = path("counts.u32")
    pairs_path = path("pairs.u32")
    for p in (counts_path, pairs_path):
        if os.path.exists(p):
            os.remove(p)
    rc, out, err = run(["--radius", repr(r), "--counts", counts_path, "--pairs", pairs_path]
                       + list(extra) + [input_path])
    check(rc == 0, "%s: exit %d, stderr: %s" % (label, rc, err.strip()))
    counts, pairs = brute_force(points, r)
    got_counts = read_u32(counts_path)
    check(got_counts == counts, "%s: counts differ from brute force (first at %s)" % (
        label, next((i for i, (a, b) in enumerate(zip(got_counts, counts)) if a != b),
                    "length %d vs %d" % (len(got_counts), len(counts)))))
    flat = read_u32(pairs_path)
    got_pairs = list(zip(flat[0::2], flat[1::2]))
    # The default order is the backend's: compared once sorted, each i < j;
    # --order sorted must be the brute force's order exactly.
    exact = "--order" in extra and list(extra)[list(extra).index("--order") + 1] == "sorted"
    check(all(i < j for i, j in got_pairs), "%s: a pair without i < j" % label)
    check((got_pairs if exact else sorted(got_pairs)) == pairs,
          "%s: pairs differ from brute force%s (%d vs %d pairs)" % (
              label, "" if exact else " once sorted", len(got_pairs), len(pairs)))
    stats = parse_json(out, label)
    check(stats["n"] == len(points), "%s: JSON n %s" % (label, stats["n"]))
    check(stats["pairs"] == len(pairs), "%s: JSON pairs %s, brute force %d" % (
        label, stats["pairs"], len(pairs)))
    check(stats["max_count"] == max(counts, default=0), "%s: JSON max_count" % label)
    mean = sum(counts) / len(points) if points else 0.0
    check(abs(stats["mean_count"] - mean) <= 5e-7 + 1e-12 * mean, "%s: JSON mean_count %s vs %s" % (
        label, stats["mean_count"], mean))
    check(stats["radius"] == r, "%s: JSON radius %r vs %r" % (label, stats["radius"], r))
    return stats


def parse_json(out, label):
    lines = [l for l in out.splitlines() if l.strip()]
    check(len(lines) == 1, "%s: stdout should be one JSON line, got %d lines" % (label, len(lines)))
    try:
        stats = json.loads(lines[0])
    except ValueError as e:
        raise Failure("%s: stdout is not JSON (%s): %s" % (label, e, lines[0]))
    for key in ("n", "radius", "pairs", "max_count", "mean_count", "backend", "threads", "seconds"):
        check(key in stats, "%s: JSON has no key %r: %s" % (label, key, lines[0]))
    return stats


# ---- cases ----

def case_text_input():
    pts = sample_points(1)
    r = 0.1
    # CSV with a header.
    text = "x,y,z\n" + "".join("%r,%r,%r\n" % p for p in pts)
    search_ok(write_text("points.csv", text), r, pts, label="CSV with header")
    # CSV with more columns, named, in another order.
    text = "id,z,rho,x,y\n" + "".join(
        "%d,%r,1000.0,%r,%r\n" % (i, p[2], p[0], p[1]) for i, p in enumerate(pts))
    search_ok(write_text("named.csv", text), r, pts, label="CSV with named columns")
    # Whitespace separated, no header, comment and blank lines, CRLF.
    text = "# particles\n\n" + "".join("  %r\t%r   %r\r\n" % p for p in pts)
    search_ok(write_text("points.txt", text), r, pts, label="whitespace text")
    # From standard input.
    text = "".join("%r %r %r\n" % p for p in pts)
    counts, pairs = brute_force(pts, r)
    rc, out, err = run(["--radius", "0.1", "-"], stdin=text.encode())
    check(rc == 0, "stdin: exit %d: %s" % (rc, err.strip()))
    check(parse_json(out, "stdin")["pairs"] == len(pairs), "stdin: pair count")
    # Ties at sqrt(2) * spacing in an exact integer lattice.
    grid = [(float(i), float(j), 0.0) for i in range(15) for j in range(15)]
    text = "x y z\n" + "".join("%r %r %r\n" % p for p in grid)
    search_ok(write_text("grid.txt", text), math.sqrt(2.0), grid, label="integer grid r=sqrt2")


def case_raw_input():
    pts = sample_points(2)
    r = 0.1
    pts32 = [tuple(to_f32(v) for v in p) for p in pts]
    search_ok(write_raw("points.f32", pts, "f"), r, pts32, label=".f32")
    search_ok(write_raw("points.f64", pts, "d"), r, pts, label=".f64")
    search_ok(write_raw("points.bin", pts, "f"), r, pts32, extra=["--format", "f32"],
              label="--format f32")
    search_ok(write_raw("points64.bin", pts, "d"), r, pts, extra=["--format", "f64"],
              label="--format f64")
    # float32 lattice with spacing 0.1: pairs near r decided on the float values.
    lat = [(to_f32(0.1 * i), to_f32(0.1 * j), to_f32(0.1 * k))
           for i in range(7) for j in range(7) for k in range(7)]
    for rr in (0.1, to_f32(0.1), 0.1 * math.sqrt(2.0)):
        search_ok(write_raw("lattice.f32", lat, "f"), rr, lat, label=".f32 lattice r=%r" % rr)
    # Empty and single-point files.
    search_ok(write_raw("empty.f64", [], "d"), 1.0, [], label="empty .f64")
    search_ok(write_raw("one.f32", [(1.0, 2.0, 3.0)], "f"), 1.0, [(1.0, 2.0, 3.0)], label="N=1")


def case_outputs():
    pts = sample_points(3, 400)
    r = 0.12
    inp = write_raw("points.f64", pts, "d")
    counts, pairs = brute_force(pts, r)
    # --counts alone.
    cp = path("only_counts.u32")
    rc, out, err = run(["--radius", repr(r), "--counts", cp, inp])
    check(rc == 0, "--counts alone: exit %d: %s" % (rc, err.strip()))
    check(read_u32(cp) == counts, "--counts alone: counts differ")
    check(parse_json(out, "--counts")["pairs"] == len(pairs), "--counts alone: pairs in JSON")
    # --pairs alone.
    pp = path("only_pairs.u32")
    rc, out, err = run(["--radius", repr(r), "--pairs", pp, inp])
    check(rc == 0, "--pairs alone: exit %d: %s" % (rc, err.strip()))
    flat = read_u32(pp)
    check(sorted(zip(flat[0::2], flat[1::2])) == pairs, "--pairs alone: pairs differ")
    # Neither: statistics only.
    rc, out, err = run(["--radius", repr(r), inp])
    check(rc == 0, "no outputs: exit %d: %s" % (rc, err.strip()))
    check(parse_json(out, "no outputs")["pairs"] == len(pairs), "no outputs: JSON pairs")
    # --pairs /dev/null.
    rc, out, err = run(["--radius", repr(r), "--pairs", "/dev/null", inp])
    check(rc == 0, "--pairs /dev/null: exit %d: %s" % (rc, err.strip()))
    check(parse_json(out, "/dev/null")["pairs"] == len(pairs), "--pairs /dev/null: JSON pairs")
    # Thread counts and backends do not change the answer.
    for extra in (["--threads", "1"], ["--threads", "3"], ["--backend", "cpu"],
                  ["--order", "sorted"], ["--order", "sorted", "--threads", "3"]):
        search_ok(inp, r, pts, extra=extra, label=" ".join(extra))


def case_order():
    # --order grid (the default; "any" is another name for it): the same pairs
    # as the brute force once sorted, each i < j, and the same file for every
    # thread count (large enough to be threaded and streamed in several parts).
    pts = sample_points(8, 6000)  # 6219 points: threaded
    r = 0.03
    inp = write_raw("order.f64", pts, "d")
    pairs = sweep_pairs(pts, r)
    files = []
    for threads, order in (("1", ["--order", "grid"]), ("2", []), ("3", ["--order", "any"])):
        pp = path("any_%s.u32" % threads)
        rc, out, err = run(["--radius", repr(r)] + order + ["--threads", threads,
                            "--pairs", pp, inp])
        check(rc == 0, "--order any: exit %d: %s" % (rc, err.strip()))
        flat = read_u32(pp)
        got = list(zip(flat[0::2], flat[1::2]))
        check(all(i < j for i, j in got), "--order any: a pair without i < j")
        check(sorted(got) == pairs, "--order any, %s threads: pairs differ from brute force "
              "once sorted (%d vs %d)" % (threads, len(got), len(pairs)))
        check(parse_json(out, "--order any")["pairs"] == len(pairs), "--order any: JSON pairs")
        files.append(flat)
    check(files[0] == files[1] == files[2], "--order any: files differ between thread counts")
    # --order sorted: by i then j
    sp = path("sorted.u32")
    rc, out, err = run(["--radius", repr(r), "--order", "sorted", "--pairs", sp, inp])
    check(rc == 0, "--order sorted: exit %d: %s" % (rc, err.strip()))
    flat = read_u32(sp)
    check(list(zip(flat[0::2], flat[1::2])) == pairs, "--order sorted: pairs differ")
    expect_error(["--radius", repr(r), "--order", "random", inp], "--order random")
    # The pairs go to the file while the search runs: a file that cannot be
    # written (a full device) is an error, not a silent truncation.
    if os.path.exists("/dev/full"):
        for order in ("sorted", "grid"):
            expect_error(["--radius", repr(r), "--order", order, "--pairs", "/dev/full", inp],
                         "--pairs /dev/full (%s)" % order)


def case_json():
    pts = sample_points(4)
    inp = write_raw("points.f64", pts, "d")
    stats = search_ok(inp, 0.1, pts, label="json")
    check(stats["backend"] in ("cpu", "glsl"), "backend %r" % stats["backend"])
    check(isinstance(stats["threads"], int) and stats["threads"] >= 1, "threads %r" % stats["threads"])
    check(isinstance(stats["seconds"], (int, float)) and stats["seconds"] >= 0, "seconds")
    rc, out, err = run(["--radius", "0.1", "--backend", "cpu", "--threads", "2", inp])
    check(rc == 0, "cpu backend: %s" % err.strip())
    check(parse_json(out, "--backend cpu")["backend"] == "cpu", "--backend cpu not reported")
    # A radius given with many digits comes back exactly.
    r = 0.1 * math.sqrt(3.0)
    check(search_ok(inp, r, pts, label="json radius")["radius"] == r, "radius round trip")


def expect_error(args, label, stdin=None):
    rc, out, err = run(args, stdin=stdin)
    check(rc > 0, "%s: exit status %d (expected a non-zero exit, not a crash)" % (label, rc))
    lines = err.splitlines()
    check(len(lines) == 1 and lines[0].strip(),
          "%s: stderr should be one line, got %d:\n%s" % (label, len(lines), err))


def case_errors():
    pts = sample_points(5, 50)
    good = write_raw("good.f32", pts, "f")
    expect_error(["--radius", "0.1", path("does_not_exist.f32")], "missing file")
    expect_error(["--radius", "0.1", path("does_not_exist.csv")], "missing text file")
    with open(path("truncated.f32"), "wb") as f:
        f.write(struct.pack("<7f", *range(7)))
    expect_error(["--radius", "0.1", path("truncated.f32")], "truncated .f32")
    with open(path("truncated.f64"), "wb") as f:
        f.write(struct.pack("<4d", *range(4)))
    expect_error(["--radius", "0.1", path("truncated.f64")], "truncated .f64")
    expect_error(["--radius", "0.1", write_text("nan.csv", "x,y,z\n0,0,0\n1,nan,0\n")], "NaN in CSV")
    expect_error(["--radius", "0.1", write_text("inf.csv", "0 0 0\n1 0 inf\n")], "Inf in text")
    expect_error(["--radius", "0.1", write_text("bad.csv", "x,y,z\n0,0,0\n1,abc,0\n")],
                 "non-numeric CSV field")
    expect_error(["--radius", "0.1", write_text("short.csv", "0,0,0\n1,2\n")], "two columns")
    for bad in ("abc", "-1", "0", "nan", "inf", "-inf", "1e400", "", "0.1x"):
        expect_error(["--radius", bad, good], "bad radius %r" % bad)
    expect_error(["--radius", "0.1", "--threads", "-2", good], "bad --threads")
    expect_error(["--radius", "0.1", "--format", "xyz", good], "unknown format")
    expect_error(["--radius", "0.1", "--backend", "gpu", good], "unknown backend")
    expect_error(["--radius", "0.1", "--counts", path("no_dir/counts.u32"), good],
                 "unwritable --counts")


def case_usage_errors():
    # Usage errors used to print the whole usage text after the message
    # (fixed in b6fcef5): one line now, like every other error.
    pts = sample_points(6, 20)
    good = write_raw("good.f64", pts, "d")
    problems = []
    for args, label in ((["--radius", "0.1", "--bogus", good], "unknown option"),
                        (["--radius"], "--radius without a value"),
                        ([good], "no --radius"),
                        (["--radius", "0.1"], "no INPUT")):
        try:
            expect_error(args, label)
        except Failure as e:
            problems.append(str(e).splitlines()[0])
    check(not problems, "; ".join(problems))


def periodic_brute_force(points, r, box, axes):
    """Counts and sorted pairs of the periodic definition: some image
    k in {-1, 0, 1} per periodic axis with t = (xi - xj) + k * L, t.t <= r*r."""
    import itertools
    lens = [box[2 * a + 1] - box[2 * a] for a in range(3)]
    ks = [(-1, 0, 1) if a in axes else (0,) for a in range(3)]
    images = list(itertools.product(*ks))
    r2 = r * r
    n = len(points)
    counts = [0] * n
    pairs = []
    for i in range(n):
        for j in range(i + 1, n):
            for k in images:
                t = [(points[i][a] - points[j][a]) + k[a] * lens[a] for a in range(3)]
                if t[0] * t[0] + t[1] * t[1] + t[2] * t[2] <= r2:
                    counts[i] += 1
                    counts[j] += 1
                    pairs.append((i, j))
                    break
    return counts, pairs


def case_periodic():
    rnd = random.Random(15)
    box = (0.0, 1.0, -0.5, 0.5, 2.0, 2.75)
    pts = [(to_f32(rnd.uniform(box[0], box[1])), to_f32(rnd.uniform(box[2], box[3])),
            to_f32(rnd.uniform(box[4], box[5]))) for _ in range(400)]
    pts += [(0.0, 0.0, 2.0), (1.0, 0.0, 2.75), (0.5, -0.5, 2.375), (0.5, 0.5, 2.375)]  # both faces
    box_text = ",".join(repr(v) for v in box)
    for fmt, name in (("f", "box.f32"), ("d", "box.f64")):
        src = write_raw(name, pts, fmt)
        for axes_text, axes in (("xyz", (0, 1, 2)), ("x", (0,)), ("zx", (0, 2))):
            for order in ("sorted", "grid"):
                counts_path = path("counts.u32")
                pairs_path = path("pairs.u32")
                rc, out, err = run(["--radius", "0.12", "--box", box_text, "--periodic", axes_text,
                                    "--order", order, "--counts", counts_path,
                                    "--pairs", pairs_path, src])
                label = "%s --periodic %s --order %s" % (name, axes_text, order)
                check(rc == 0, "%s: exit %d, stderr: %s" % (label, rc, err.strip()))
                counts, pairs = periodic_brute_force(pts, 0.12, box, axes)
                check(read_u32(counts_path) == counts, "%s: counts differ" % label)
                flat = read_u32(pairs_path)
                got = list(zip(flat[0::2], flat[1::2]))
                if order == "grid":
                    got.sort()
                check(got == pairs, "%s: pairs differ (%d vs %d)" % (label, len(got), len(pairs)))
                check(parse_json(out, label)["pairs"] == len(pairs), "%s: JSON pairs" % label)
    # Errors: one line on stderr, non-zero exit, no output file left behind.
    src = path("box.f64")
    outside = write_raw("outside.f64", pts + [(1.5, 0.0, 2.1)], "d")
    bad = [(["--box", "0,1,0,1,0,1,0", "--periodic", "x"], "seven numbers"),
           (["--box", "0,1,0,1,0", "--periodic", "x"], "five numbers"),
           (["--box", "0,1,a,1,0,1", "--periodic", "x"], "not a number"),
           (["--box", "0,0,-0.5,0.5,2,2.75", "--periodic", "x"], "max == min"),
           (["--box", "1,0,-0.5,0.5,2,2.75", "--periodic", "x"], "max < min"),
           (["--box", "0,1,nan,0.5,2,2.75", "--periodic", "y"], "NaN"),
           (["--box", "0,1,-0.5,0.5,2,inf", "--periodic", "xz"], "Inf"),
           (["--box", box_text, "--periodic", "w"], "axis letter w"),
           (["--box", box_text, "--periodic", "xx"], "axis twice"),
           (["--box", box_text, "--periodic", ""], "no axis"),
           (["--box", box_text], "--box without --periodic"),
           (["--periodic", "x"], "--periodic without --box"),
           (["--box", "0,0.2,-0.5,0.5,2,2.75", "--periodic", "x"], "2r > L")]
    for extra, label in bad:
        for p in (path("err_counts.u32"), path("err_pairs.u32")):
            if os.path.exists(p):
                os.remove(p)
        expect_error(["--radius", "0.12"] + extra + ["--counts", path("err_counts.u32"),
                                                     "--pairs", path("err_pairs.u32"), src], label)
        check(not os.path.exists(path("err_counts.u32")) and not os.path.exists(path("err_pairs.u32")),
              "%s: an output file was written" % label)
    for p in (path("err_counts.u32"), path("err_pairs.u32")):
        if os.path.exists(p):
            os.remove(p)
    rc, out, err = run(["--radius", "0.12", "--box", box_text, "--periodic", "x",
                        "--counts", path("err_counts.u32"), "--pairs", path("err_pairs.u32"), outside])
    check(rc == 1 and "outside the periodic box" in err and "positions[404].x" in err,
          "point outside the box: exit %d, stderr %s" % (rc, err.strip()))
    check(not os.path.exists(path("err_counts.u32")) and not os.path.exists(path("err_pairs.u32")),
          "point outside the box: an output file was written")


CASES = {
    "periodic": case_periodic,
    "text_input": case_text_input,
    "raw_input": case_raw_input,
    "outputs": case_outputs,
    "json": case_json,
    "order": case_order,
    "errors": case_errors,
    "usage_errors": case_usage_errors,
}


def main():
    global CLI, WORK
    ap = argparse.ArgumentParser()
    ap.add_argument("--cli", required=True)
    ap.add_argument("--work", required=True)
    ap.add_argument("case", choices=sorted(CASES))
    a = ap.parse_args()
    CLI = a.cli
    WORK = a.work
    os.makedirs(WORK, exist_ok=True)
    try:
        CASES[a.case]()
    except Failure as e:
        print("FAIL %s: %s" % (a.case, e))
        return 1
    print("PASS %s" % a.case)
    return 0


if __name__ == "__main__":
    sys.exit(main())

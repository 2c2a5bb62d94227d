#!/usr/bin/env python3
"""Bad input through sphnb-search, beyond tests/c/test_cli.py (whose brute
force and helpers it reuses):

    stress_cli.py --cli PATH/sphnb-search --work DIR CASE

CASE: empty | malformed | radius | mutations
Every run must end within its timeout, by exit 0 with one JSON line whose
pairs match the brute force, or by exit 1 (bad input) or 2 (usage) with one
line on stderr; never a
signal (crash) or another code. Exit status 0 = pass, 1 = fail.
"""
import argparse
import importlib.util
import json
import os
import random
import struct
import subprocess
import sys

HERE = os.path.dirname(os.path.abspath(__file__))
spec = importlib.util.spec_from_file_location("test_cli", os.path.join(HERE, "..", "c", "test_cli.py"))
tc = importlib.util.module_from_spec(spec)
spec.loader.exec_module(tc)

CLI = WORK = None
failures = []


def check(cond, msg):
    if not cond:
        failures.append(msg)
        print("FAIL:", msg, flush=True)
    return cond


def path(name):
    return os.path.join(WORK, name)


def write(name, data):
    with open(path(name), "wb") as f:
        f.write(data)
    return path(name)


def run(args, stdin=None, timeout=60):
    try:
        p = subprocess.run([CLI] + args, input=stdin, stdout=subprocess.PIPE, stderr=subprocess.PIPE,
                           timeout=timeout)
    except subprocess.TimeoutExpired:
        check(False, "%s: hung (> %d s)" % (args, timeout))
        return None
    return p.returncode, p.stdout.decode("utf-8", "replace"), p.stderr.decode("utf-8", "replace")


def outcome(args, label, stdin=None, points=None, radius=None):
    """Runs and checks the exit contract; returns 'ok', 'error' or None."""
    r = run(args, stdin)
    if r is None:
        return None
    rc, out, err = r
    # 1: bad input, 2: usage error (both one line on stderr)
    if not check(rc in (0, 1, 2), "%s: exit %d (signal or unexpected code), stderr %r" % (label, rc, err[-300:])):
        return None
    if rc != 0:
        lines = [l for l in err.splitlines() if l.strip()]
        check(len(lines) == 1 and lines[0].startswith("sphnb-search: "),
              "%s: error output is not one 'sphnb-search: ...' line: %r" % (label, err[:300]))
        check(out == "", "%s: stdout on error: %r" % (label, out[:200]))
        return "error"
    try:
        j = json.loads(out)
    except ValueError:
        check(False, "%s: stdout is not JSON: %r" % (label, out[:200]))
        return None
    if points is not None:
        counts, pairs = tc.brute_force(points, radius)
        check(j["n"] == len(points) and j["pairs"] == len(pairs),
              "%s: n %s pairs %s, brute force %d / %d" % (label, j["n"], j["pairs"], len(points), len(pairs)))
    return "ok"


def expect(kind, args, label, **kw):
    got = outcome(args, label, **kw)
    check(got == kind, "%s: %s, expected %s" % (label, got, kind))


def case_empty():
    for name, data in (("empty.f32", b""), ("empty.f64", b""), ("empty.csv", b""),
                       ("header_only.csv", b"x,y,z\n"), ("blank.txt", b"\n\n   \n\t\n"),
                       ("comments.txt", b"# nothing\n# here\n")):
        p = write(name, data)
        r = run(["--radius", "0.1", "--counts", path(name + ".counts"), "--pairs", path(name + ".pairs"), p])
        if r is None:
            continue
        rc, out, err = r
        check(rc == 0 and json.loads(out)["n"] == 0, "%s: rc %d, %r %r" % (name, rc, out[:100], err[:100]))
        check(os.path.getsize(path(name + ".counts")) == 0 and os.path.getsize(path(name + ".pairs")) == 0,
              "%s: empty input wrote non-empty outputs" % name)
    expect("ok", ["--radius", "0.1", "--format", "f64", "-"], "empty stdin", stdin=b"")
    expect("ok", ["--radius", "0.1", "--format", "text", "/dev/null"], "/dev/null")


def case_malformed():
    pts = [(0.1 * i, 0.05 * (i % 3), 0.0) for i in range(30)]
    good64 = b"".join(struct.pack("<3d", *p) for p in pts)
    good32 = b"".join(struct.pack("<3f", *p) for p in pts)
    for cut in (1, 7, 8, 23, 25, len(good64) - 1):
        expect("error", ["--radius", "0.1", write("cut%d.f64" % cut, good64[:cut])], "f64 cut at %d" % cut)
    for cut in (1, 4, 11, 13, len(good32) - 3):
        expect("error", ["--radius", "0.1", write("cut%d.f32" % cut, good32[:cut])], "f32 cut at %d" % cut)
    expect("error", ["--radius", "0.1", write("extra.f64", good64 + b"\0")], "f64 one byte too many")
    # raw NaN / Inf / huge values in binary files
    for name, v in (("nan", float("nan")), ("inf", float("inf")), ("ninf", float("-inf"))):
        bad = bytearray(good64)
        bad[8 * 40:8 * 41] = struct.pack("<d", v)
        expect("error", ["--radius", "0.1", write("%s.f64" % name, bytes(bad))], "f64 with %s" % name)
    p = [(1e308, 0, 0), (-1e308, 0, 0), (0, 0, 0)]
    expect("ok", ["--radius", "1e308", write("huge.f64", b"".join(struct.pack("<3d", *q) for q in p))],
           "f64 +-1e308", points=p, radius=1e308)
    # binary data given as text
    expect("error", ["--radius", "0.1", write("binary.csv", good64)], "binary as CSV")
    expect("error", ["--radius", "0.1", "--format", "text", write("binary.dat", good32)], "binary as text")
    rng = random.Random(7)
    latin = bytes(rng.randrange(1, 256) for _ in range(4000)).replace(b"\0", b"x")
    expect("error", ["--radius", "0.1", write("garbage.txt", latin)], "random bytes as text")
    # text oddities
    expect("error", ["--radius", "0.1", write("mid_header.csv", b"0,0,0\nx,y,z\n1,1,1\n")], "header in the middle")
    expect("error", ["--radius", "0.1", write("one_col.csv", b"1\n2\n3\n")], "one column")
    expect("error", ["--radius", "0.1", write("overflow.csv", b"0 0 0\n1e999 0 0\n")], "1e999")
    expect("error", ["--radius", "0.1", write("nan_text.csv", b"0 0 0\nnan 0 0\n")], "nan in text")
    expect("error", ["--radius", "0.1", write("trailing.csv", b"0,0,0\n1,1,1x\n")], "trailing letters")
    crlf = [(0, 0, 0), (0.05, 0, 0), (0.3, 0.3, 0.3)]
    expect("ok", ["--radius", "0.1", write("crlf.csv", b"x,y,z\r\n0,0,0\r\n0.05,0,0\r\n0.3,0.3,0.3\r\n")],
           "CRLF", points=crlf, radius=0.1)
    expect("ok", ["--radius", "0.1", write("semicolons.csv", b"0;0;0\n0.05;0;0\n0.3;0.3;0.3\n")],
           "semicolons", points=crlf, radius=0.1)
    expect("ok", ["--radius", "0.1", write("no_newline.csv", b"0 0 0\n0.05 0 0\n0.3 0.3 0.3")],
           "no final newline", points=crlf, radius=0.1)
    # a 4 MB line and 100 fields a line: no crash, a clear outcome
    outcome(["--radius", "0.1", write("long_line.txt", b"1" * (4 << 20) + b" 0 0\n")], "4 MB line")
    outcome(["--radius", "0.1", write("wide.csv", (",".join(["0.5"] * 100) + "\n").encode() * 3)], "100 fields")
    expect("error", ["--radius", "0.1", WORK], "a folder as INPUT")


def case_radius():
    pts = [(0, 0, 0), (0.05, 0, 0), (0.1, 0, 0)]
    good = write("r.f64", b"".join(struct.pack("<3d", *p) for p in pts))
    for bad in ("-0", "1e-400", "0x0", " ", "--1", "nan(1)", "infinity", "1,5", "0.1.2"):
        expect("error", ["--radius", bad, good], "radius %r" % bad)
    for ok, value in (("+0.1", 0.1), ("1e-300", 1e-300), ("0x1.99999999999ap-4", 0.1), ("1e308", 1e308)):
        expect("ok", ["--radius", ok, good], "radius %r" % ok, points=pts, radius=value)
    expect("error", ["--radius", "0.1", "--threads", "99999999999999999999", good], "--threads overflow")


def case_mutations():
    rng = random.Random(int(os.environ.get("SPHNB_CLI_FUZZ_SEED", "11")))
    base_pts = tc.sample_points(3, 60)
    text = ("x,y,z\n" + "".join("%r,%r,%r\n" % p for p in base_pts)).encode()
    raw = b"".join(struct.pack("<3d", *p) for p in base_pts)
    tokens = [b"nan", b"inf", b"-", b"e", b"1e308", b",", b";", b" ", b"\n", b"\0", b"x", b"\r", b"\"", b"#"]
    kinds = {"ok": 0, "error": 0}
    for k in range(250):
        src = bytearray(text if k % 2 == 0 else raw)
        for _ in range(rng.randrange(1, 6)):
            op = rng.randrange(4)
            at = rng.randrange(len(src)) if src else 0
            if op == 0 and src:
                src[at] = rng.randrange(256)
            elif op == 1:
                src[at:at] = rng.choice(tokens)
            elif op == 2 and src:
                del src[at:at + rng.randrange(1, 40)]
            else:
                src[at:at] = bytes(rng.randrange(256) for _ in range(rng.randrange(1, 24)))
        name = "m%03d.%s" % (k, "csv" if k % 2 == 0 else "f64")
        got = outcome(["--radius", "0.1", "--pairs", os.devnull, write(name, bytes(src))], "mutation %s" % name)
        if got:
            kinds[got] += 1
    print("mutations: %(ok)d accepted, %(error)d rejected with one line" % kinds)


CASES = {"empty": case_empty, "malformed": case_malformed, "radius": case_radius, "mutations": case_mutations}


def main():
    global CLI, WORK
    ap = argparse.ArgumentParser()
    ap.add_argument("--cli", required=True)
    ap.add_argument("--work", required=True)
    ap.add_argument("case", choices=sorted(CASES))
    a = ap.parse_args()
    CLI, WORK = a.cli, a.work
    tc.CLI, tc.WORK = a.cli, a.work
    os.makedirs(WORK, exist_ok=True)
    CASES[a.case]()
    if failures:
        print("FAIL %s: %d problem(s)" % (a.case, len(failures)))
        return 1
    print("PASS %s" % a.case)
    return 0


if __name__ == "__main__":
    sys.exit(main())

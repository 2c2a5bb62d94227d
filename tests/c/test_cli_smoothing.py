#!/usr/bin/env python3
"""sphnb-search --smoothing-length / --support / --definition / --strict
against a numpy brute force of the header's definitions (R_i = K h_i,
d2 = (dx*dx + dy*dy) + dz*dz in double, self excluded): counts, pairs
(ordered (i, j) with j a neighbour of i for gather and scatter, unordered
i < j for symmetric and mean), the JSON "pairs", float32 and float64 input,
--strict with --radius; and its errors (no output file left behind).

    test_cli_smoothing.py --cli PATH --work DIR
"""
import argparse
import json
import os
import subprocess
import sys

import numpy as np


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--cli", required=True)
    ap.add_argument("--work", required=True)
    a = ap.parse_args()
    os.makedirs(a.work, exist_ok=True)
    w = lambda name: os.path.join(a.work, name)
    rng = np.random.default_rng(3)
    n, K = 2500, 1.5
    failures = []

    def run(args, expect_ok=True):
        out = subprocess.run([a.cli] + args, capture_output=True, text=True)
        if expect_ok and out.returncode != 0:
            failures.append("%s: exit %d: %s" % (args, out.returncode, out.stderr.strip()))
            return None
        return out

    for dtype, ext in (("<f8", "f64"), ("<f4", "f32")):
        p = np.concatenate([rng.normal(0, 0.05, (n // 3, 3)), rng.uniform(-0.5, 0.5, (n - n // 3, 3))])
        p = p.astype(dtype)
        h = (0.01 * 10 ** rng.uniform(0, 1.5, n)).astype(dtype)
        p.tofile(w("p." + ext))
        h.tofile(w("h." + ext))
        x = p.astype(np.float64)
        R = K * h.astype(np.float64)
        d = x[:, None, :] - x[None, :, :]
        d2 = (d[..., 0] * d[..., 0] + d[..., 1] * d[..., 1]) + d[..., 2] * d[..., 2]
        for strict in (False, True):
            le = np.less if strict else np.less_equal
            in_i = le(d2, (R * R)[:, None])   # j in i's kernel
            in_j = le(d2, (R * R)[None, :])   # i in j's kernel
            mean = 0.5 * (R[:, None] + R[None, :])
            rel = {"gather": in_i, "scatter": in_j, "symmetric": in_i | in_j, "mean": le(d2, mean * mean)}
            for name, m in rel.items():
                m = m.copy()
                np.fill_diagonal(m, False)
                args = ["--smoothing-length", w("h." + ext), "--support", repr(K), "--definition", name,
                        "--counts", w("c.u32"), "--pairs", w("pairs.u32"), w("p." + ext)]
                if strict:
                    args.insert(0, "--strict")
                out = run(args)
                if out is None:
                    continue
                label = "%s %s%s" % (ext, name, " strict" if strict else "")
                counts = np.fromfile(w("c.u32"), "<u4")
                pairs = np.fromfile(w("pairs.u32"), "<u4").reshape(-1, 2)
                if not np.array_equal(counts, m.sum(axis=1)):
                    failures.append("%s: counts differ in %d particles" % (label, int((counts != m.sum(axis=1)).sum())))
                if name in ("gather", "scatter"):
                    want = np.argwhere(m)          # (i, j), sorted by i then j
                else:                              # unordered: in grid order, compared sorted
                    want = np.argwhere(np.triu(m, 1))
                    pairs = pairs[np.lexsort((pairs[:, 1], pairs[:, 0]))]
                if pairs.shape != want.shape or not np.array_equal(pairs, want):
                    failures.append("%s: %d pairs, expected %d" % (label, len(pairs), len(want)))
                js = json.loads(out.stdout)
                if js["pairs"] != len(want) or js["definition"] != name or js["strict"] != int(strict):
                    failures.append("%s: JSON %s" % (label, out.stdout.strip()))

    # --strict with --radius: a lattice at spacing r has no strict neighbours
    g = np.stack(np.meshgrid(*[np.arange(6.0)] * 3, indexing="ij"), -1).reshape(-1, 3)
    g.astype("<f8").tofile(w("g.f64"))
    for strict, expect in ((False, 3 * 5 * 36), (True, 0)):
        out = run((["--strict"] if strict else []) + ["--radius", "1", w("g.f64")])
        if out is not None and json.loads(out.stdout)["pairs"] != expect:
            failures.append("lattice strict=%s: %s" % (strict, out.stdout.strip()))

    # errors: a clear message, a non-zero exit, no pairs file left behind
    hb = np.full(n, 0.02)
    hb[17] = -1.0
    hb.tofile(w("bad.f64"))
    np.full(10, 0.02).tofile(w("short.f64"))
    base = ["--support", "1", "--definition", "gather", "--pairs", w("err.u32"), w("p.f64")]
    cases = [
        (["--smoothing-length", w("bad.f64")] + base, "h[17]"),
        (["--smoothing-length", w("short.f64")] + base, "2500 particles"),
        (["--smoothing-length", w("h.f64"), "--radius", "0.1"] + base, "exclude each other"),
        (["--smoothing-length", w("h.f64"), "--support", "0", "--definition", "gather", w("p.f64")], "--support"),
        (["--smoothing-length", w("h.f64"), "--support", "1", "--definition", "nearest", w("p.f64")], "nearest"),
        (["--smoothing-length", w("h.f64"), w("p.f64")], "go together"),
    ]
    for args, needle in cases:
        if os.path.exists(w("err.u32")):
            os.remove(w("err.u32"))
        out = run(args, expect_ok=False)
        if out.returncode == 0 or needle not in out.stderr:
            failures.append("%s: exit %d, stderr %r (expected %r)" % (args, out.returncode, out.stderr, needle))
        if os.path.exists(w("err.u32")):
            failures.append("%s: left %s behind" % (args, w("err.u32")))

    for f in failures:
        print("FAIL:", f)
    print("%d failures" % len(failures))
    return 1 if failures else 0


if __name__ == "__main__":
    sys.exit(main())

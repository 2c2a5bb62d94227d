#!/usr/bin/env python3
"""sphnb-search --sets / --active / --mask against a numpy brute force that
applies the same rules (i counts j when |xi - xj| <= r, i and j are active in
the mask, and (set(i), set(j)) is an active combination; a pair is written
when either direction is active), plus its error messages.

    test_cli_sets.py --cli PATH --work DIR
"""
import argparse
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
    rng = np.random.default_rng(5)
    n, r = 3000, 0.07
    p = rng.uniform(0, 1, (n, 3))
    p.astype("<f8").tofile(w("p.f64"))
    ids = np.where(rng.uniform(0, 1, n) < 0.3, 2, np.where(rng.uniform(0, 1, n) < 0.5, 1, 0)).astype("<u4")
    ids.tofile(w("ids.u32"))
    mask = (rng.uniform(0, 1, n) < 0.85).astype("u1") * rng.integers(1, 255, n).astype("u1")
    mask.tofile(w("mask.u8"))

    d = p[:, None, :] - p[None, :, :]
    d2 = (d[..., 0] * d[..., 0] + d[..., 1] * d[..., 1]) + d[..., 2] * d[..., 2]
    near = d2 <= r * r
    np.fill_diagonal(near, False)

    failures = []

    def run(extra):
        out = subprocess.run([a.cli, "--radius", repr(r), "--counts", w("c.u32"), "--pairs", w("p.u32"),
                              w("p.f64")] + extra, capture_output=True, text=True)
        if out.returncode != 0:
            failures.append("%s: exit %d: %s" % (extra, out.returncode, out.stderr.strip()))
            return None, None
        return np.fromfile(w("c.u32"), "<u4"), np.fromfile(w("p.u32"), "<u4").reshape(-1, 2)

    for text in (None, "0:0,0:1,1:0,0:2", "2:1", "0:0,1:1,2:2"):
        for use_mask in (False, True):
            active = np.ones((3, 3), bool)
            if text:
                active[:] = False
                for qc in text.split(","):
                    q, c = map(int, qc.split(":"))
                    active[q, c] = True
            finds = near & active[ids[:, None], ids[None, :]]
            if use_mask:
                finds &= (mask[:, None] > 0) & (mask[None, :] > 0)
            counts = finds.sum(1)
            pairs = np.argwhere(np.triu(finds | finds.T, 1))
            # with a mask sorted by i then j; without, the default (grid)
            # order, compared once sorted
            extra = ["--sets", w("ids.u32")] + (["--active", text] if text else []) + \
                    (["--mask", w("mask.u8"), "--order", "sorted"] if use_mask else [])
            c, pp = run(extra)
            if c is None:
                continue
            if not use_mask:
                if len(pp) and not (pp[:, 0] < pp[:, 1]).all():
                    failures.append("%s: a pair without i < j" % extra)
                pp = pp[np.lexsort((pp[:, 1], pp[:, 0]))]
            if not np.array_equal(c, counts) or not np.array_equal(pp, pairs):
                failures.append("%s: counts %s, pairs %d (expected %d)" % (
                    extra, "equal" if np.array_equal(c, counts) else "differ", len(pp), len(pairs)))
    # the library's table grammar (sphnb_parse_table): the same tables written
    # other ways give the same files
    for text, same_as in (("0:*", "0:0,0:1,0:2"), ("0 : 1; 2:0\t1:1", "0:1,2:0,1:1"),
                          ("All", None), ("auto", None)):
        c1, p1 = run(["--sets", w("ids.u32"), "--active", text])
        c2, p2 = run(["--sets", w("ids.u32")] + (["--active", same_as] if same_as else []))
        if c1 is not None and c2 is not None and (not np.array_equal(c1, c2) or
                                                  not np.array_equal(p1, p2)):
            failures.append("--active %r differs from %r" % (text, same_as or "no --active"))

    # a mask alone (one set)
    finds = near & (mask[:, None] > 0) & (mask[None, :] > 0)
    c, pp = run(["--mask", w("mask.u8"), "--order", "sorted"])
    if c is not None and (not np.array_equal(c, finds.sum(1)) or
                          not np.array_equal(pp, np.argwhere(np.triu(finds, 1)))):
        failures.append("--mask alone differs from the brute force")

    # errors: one line on stderr, non-zero exit
    np.arange(n - 1, dtype="<u4").tofile(w("short.u32"))
    np.full(n, 40, dtype="<u4").tofile(w("big.u32"))
    for extra, label in ((["--sets", w("short.u32")], "--sets of the wrong size"),
                         (["--sets", w("big.u32")], "set id above 31"),
                         (["--sets", w("ids.u32"), "--active", "0-1"], "malformed --active"),
                         (["--sets", w("ids.u32"), "--active", "0:7"], "--active set out of range"),
                         (["--mask", w("missing.u8")], "missing --mask file")):
        out = subprocess.run([a.cli, "--radius", "0.1", w("p.f64")] + extra, capture_output=True, text=True)
        lines = out.stderr.strip().splitlines()
        if out.returncode == 0 or len(lines) != 1:
            failures.append("%s: exit %d, stderr %r" % (label, out.returncode, out.stderr))
    for f in failures:
        print("FAIL", f)
    print("PASS sets" if not failures else "FAILED sets (%d)" % len(failures))
    return 1 if failures else 0


if __name__ == "__main__":
    sys.exit(main())

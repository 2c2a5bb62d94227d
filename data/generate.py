#!/usr/bin/env python3
"""Generates the project's own particle sets (no third-party data).

  python3 data/generate.py damBreak N OUT.f32|.f64|.csv [--seed S]
  python3 data/generate.py blobs N OUT ...
  python3 data/generate.py sheet N OUT ...
  python3 data/generate.py lattice N OUT ...
  python3 data/generate.py periodic N OUT ...

damBreak  jittered lattice block, spacing 0.01, jitter +-0.1 spacing, aspect
          1:2:1 (at N = 1M: 79 x 158 x 79), the classic dam-break column.
blobs     clustered: a few dense Gaussian blobs over a uniform background
          (very uneven density: the hard case for grids).
sheet     2D jittered lattice in the x-y plane, z = 0 exactly.
lattice   damBreak without jitter: an exact cubic lattice (as rounded to the
          output type), many pairs exactly at 1, sqrt(2), 2, ... spacings.
periodic  a fully periodic box (a Taylor-Green or turbulence start): m^3 >= N
          lattice points of spacing 0.01 filling [0, L)^3, L = m * 0.01, the
          first N of them, without jitter; the box is printed (for
          --box / PeriodicBox). In that box every particle of a whole lattice
          has the same neighbours, across the faces included.

Only the standard library and numpy (Debian: python3-numpy) are used.
"""
import argparse
import math
import sys

import numpy as np


def dam_break(n, rng, spacing=0.01, jitter=0.1):
    # nx : ny : nz = 1 : 2 : 1 with nx * ny * nz >= n, then the first n points.
    nx = max(1, round((n / 2) ** (1.0 / 3.0)))
    while nx * 2 * nx * nx < n:
        nx += 1
    ny, nz = 2 * nx, nx
    i = np.arange(n)
    ix, iy, iz = i % nx, (i // nx) % ny, i // (nx * ny)
    p = np.stack([ix, iy, iz], axis=1).astype(np.float64) * spacing
    p += rng.uniform(-jitter * spacing, jitter * spacing, size=p.shape)
    return p


def blobs(n, rng, spacing=0.01):
    side = spacing * (n ** (1.0 / 3.0))
    n_bg = n // 4
    bg = rng.uniform(0.0, side, size=(n_bg, 3))
    k = 6
    centres = rng.uniform(0.2 * side, 0.8 * side, size=(k, 3))
    widths = side * np.array([0.01, 0.02, 0.03, 0.05, 0.08, 0.1])
    parts = [bg]
    per = (n - n_bg) // k
    for c in range(k):
        m = per if c < k - 1 else n - n_bg - per * (k - 1)
        parts.append(centres[c] + rng.normal(0.0, widths[c], size=(m, 3)))
    return np.concatenate(parts)


def sheet(n, rng, spacing=0.01, jitter=0.1):
    nx = max(1, math.ceil(math.sqrt(n)))
    i = np.arange(n)
    p = np.zeros((n, 3))
    p[:, 0] = (i % nx) * spacing
    p[:, 1] = (i // nx) * spacing
    p[:, :2] += rng.uniform(-jitter * spacing, jitter * spacing, size=(n, 2))
    return p


def periodic(n, rng, spacing=0.01):
    m = max(1, round(n ** (1.0 / 3.0)))
    while m ** 3 < n:
        m += 1
    i = np.arange(n)
    return np.stack([i % m, (i // m) % m, i // (m * m)], axis=1).astype(np.float64) * spacing


def write(points, path):
    if path.endswith(".f32"):
        points.astype("<f4").tofile(path)
    elif path.endswith(".f64"):
        points.astype("<f8").tofile(path)
    else:
        np.savetxt(path, points, delimiter=",", header="x,y,z", comments="", fmt="%.9g")


def main():
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("kind", choices=["damBreak", "blobs", "sheet", "lattice", "periodic"])
    ap.add_argument("n", type=int)
    ap.add_argument("out")
    ap.add_argument("--seed", type=int, default=1)
    a = ap.parse_args()
    rng = np.random.default_rng(a.seed)
    kinds = {"damBreak": dam_break, "blobs": blobs, "sheet": sheet,
             "lattice": lambda n, rng: dam_break(n, rng, jitter=0.0), "periodic": periodic}
    points = kinds[a.kind](a.n, rng)
    write(points, a.out)
    box = ""
    if a.kind == "periodic":
        m = max(1, round(a.n ** (1.0 / 3.0)))
        while m ** 3 < a.n:
            m += 1
        box = ", box 0,%.17g,0,%.17g,0,%.17g" % ((m * 0.01,) * 3)
    print(f"{a.out}: {len(points)} particles ({a.kind}, seed {a.seed}){box}", file=sys.stderr)


if __name__ == "__main__":
    main()

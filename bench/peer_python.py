#!/usr/bin/env python3
"""Python peers of bench/run_benchmarks.py: scipy's cKDTree and a numpy brute force.

    python3 bench/peer_python.py MODE RADIUS WORKERS INPUT.f32|.f64 [COUNTS_OUT [PAIRS_OUT]]

MODE
  kdtree-pairs   cKDTree(points) then query_pairs(r, output_type='ndarray')
                 (single-threaded: query_pairs has no workers argument)
  kdtree-counts  cKDTree(points) then query_ball_point(points, r,
                 return_length=True, workers=WORKERS) - 1 (self excluded)
  brute          numpy, chunked rows against the rest: dx = xi - xj in double,
                 dx*dx + dy*dy + dz*dz <= r*r, left to right (numpy does not
                 fuse), i.e. the neighbour definition itself. O(N^2): small N.

Timed: from the points in memory (float64, as cKDTree keeps them) to the
pairs / counts in memory. Prints one JSON line (seconds, CPU seconds and
minor page faults of the search from getrusage, phases, resident
memory after loading and VmHWM right after the search); then, untimed, writes
the counts (uint32) and the pairs sorted by i then j (uint32 i, j, i < j).
"""
import json
import resource
import sys
import time

import numpy as np


def status_kib(field):
    try:
        with open("/proc/self/status") as f:
            for line in f:
                if line.startswith(field + ":"):
                    return int(line.split()[1])
    except OSError:
        pass
    return -1


def brute(p, r):
    n = len(p)
    r2 = r * r
    x, y, z = (np.ascontiguousarray(p[:, a]) for a in range(3))
    counts = np.zeros(n, dtype=np.int64)
    out_i, out_j = [], []
    chunk = max(1, min(n, 2 ** 22 // max(n, 1)))
    for a in range(0, n, chunk):
        b = min(n, a + chunk)
        # rows a..b-1 against columns a.. (upper triangle, j > i)
        dx = x[a:b, None] - x[None, a:]
        dy = y[a:b, None] - y[None, a:]
        dz = z[a:b, None] - z[None, a:]
        d2 = dx * dx + dy * dy
        d2 += dz * dz
        hit = d2 <= r2
        ii, jj = np.nonzero(hit)
        ii = ii + a
        jj = jj + a
        keep = jj > ii
        ii, jj = ii[keep], jj[keep]
        out_i.append(ii.astype(np.uint32))
        out_j.append(jj.astype(np.uint32))
    pi = np.concatenate(out_i) if out_i else np.zeros(0, np.uint32)
    pj = np.concatenate(out_j) if out_j else np.zeros(0, np.uint32)
    counts += np.bincount(pi, minlength=n)
    counts += np.bincount(pj, minlength=n)
    return counts, np.stack([pi, pj], axis=1)


def main():
    if len(sys.argv) not in (5, 6, 7):
        sys.exit(__doc__)
    mode, r, workers, path = sys.argv[1], float(sys.argv[2]), int(sys.argv[3]), sys.argv[4]
    dtype = "<f8" if path.endswith(".f64") else "<f4"
    p = np.fromfile(path, dtype=dtype).reshape(-1, 3).astype(np.float64)
    n = len(p)
    if mode != "brute":
        from scipy.spatial import cKDTree

    rss_loaded = status_kib("VmRSS")
    phases = {}
    pairs = None
    ru0 = resource.getrusage(resource.RUSAGE_SELF)
    t0 = time.perf_counter()
    if mode == "brute":
        counts, pairs = brute(p, r)
        phases["query"] = time.perf_counter() - t0
    else:
        tree = cKDTree(p)
        t1 = time.perf_counter()
        phases["build"] = t1 - t0
        if mode == "kdtree-pairs":
            pairs = tree.query_pairs(r, output_type="ndarray")
        elif mode == "kdtree-counts":
            counts = tree.query_ball_point(p, r, return_length=True, workers=workers) - 1
        else:
            sys.exit("unknown mode %s" % mode)
        phases["query"] = time.perf_counter() - t1
    seconds = time.perf_counter() - t0
    ru1 = resource.getrusage(resource.RUSAGE_SELF)
    cpu = (ru1.ru_utime + ru1.ru_stime) - (ru0.ru_utime + ru0.ru_stime)
    hwm = status_kib("VmHWM")
    if pairs is not None:
        npairs = len(pairs)
    else:
        npairs = int(counts.sum()) // 2
    print(json.dumps({"n": n, "radius": r, "pairs": npairs, "threads": workers if mode == "kdtree-counts" else 1,
                      "seconds": seconds, "cpu_seconds": cpu,
                      "search_faults": ru1.ru_minflt - ru0.ru_minflt, "phases": phases, "rss_loaded_kib": rss_loaded, "hwm_kib": hwm}),
          flush=True)
    if len(sys.argv) >= 6:
        if pairs is not None and len(sys.argv) == 7:
            pairs = np.asarray(pairs, dtype=np.int64).reshape(-1, 2)
            lo = np.minimum(pairs[:, 0], pairs[:, 1]).astype(np.uint64)
            hi = np.maximum(pairs[:, 0], pairs[:, 1]).astype(np.uint64)
            key = np.sort((lo << np.uint64(32)) | hi)
            out = np.empty((len(key), 2), dtype="<u4")
            out[:, 0] = key >> np.uint64(32)
            out[:, 1] = key & np.uint64(0xFFFFFFFF)
            out.tofile(sys.argv[6])
            if mode == "kdtree-pairs":
                counts = np.bincount(out[:, 0], minlength=n) + np.bincount(out[:, 1], minlength=n)
        counts.astype("<u4").tofile(sys.argv[5])


if __name__ == "__main__":
    main()

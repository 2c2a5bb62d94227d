"""Helpers shared by the pvbatch tests of the SPH Neighbors plugin.

Exit codes: 0 pass, 1 fail, 77 skip (ctest SKIP_RETURN_CODE).
"""
import os
import sys

import numpy as np

SKIP = 77
_failures = []


def check(cond, msg):
    if not cond:
        _failures.append(msg)
        print("FAIL:", msg, flush=True)
    return cond


def skip(msg):
    print("SKIP:", msg, flush=True)
    sys.exit(SKIP)


def failures():
    return list(_failures)


def finish(name):
    if _failures:
        print("%s: %d check(s) failed" % (name, len(_failures)), flush=True)
        sys.exit(1)
    print("%s: all checks passed" % name, flush=True)
    sys.exit(0)


def load_plugin(path, ns):
    from paraview.simple import LoadPlugin
    if not os.path.exists(path):
        print("FAIL: plugin %s not built" % path, flush=True)
        sys.exit(1)
    LoadPlugin(path, remote=False, ns=ns)


def fetch(proxy, time=None):
    from paraview import servermanager
    if time is None:
        proxy.UpdatePipeline()
    else:
        proxy.UpdatePipeline(time)
    return servermanager.Fetch(proxy)


def array(data, name):
    from vtkmodules.util.numpy_support import vtk_to_numpy
    a = data.GetPointData().GetArray(name)
    return None if a is None else vtk_to_numpy(a)


def field(data, name):
    a = data.GetFieldData().GetAbstractArray(name)
    if a is None or a.GetNumberOfTuples() < 1:
        return None
    return a.GetVariantValue(0).ToString() if a.IsA("vtkStringArray") else a.GetVariantValue(0).ToDouble()


def points(data):
    from vtkmodules.util.numpy_support import vtk_to_numpy
    return vtk_to_numpy(data.GetPoints().GetData()).astype(np.float64)


def brute_counts(p, r, rows=None):
    """Neighbour counts of the particles `rows` (all when None) among all of p,
    with the definition of sphnb.h: double, (dx*dx + dy*dy) + dz*dz <= r*r."""
    p = np.asarray(p, dtype=np.float64)
    rows = np.arange(len(p)) if rows is None else np.asarray(rows)
    out = np.empty(len(rows), dtype=np.int64)
    r2 = r * r
    for b in range(0, len(rows), 256):
        q = p[rows[b:b + 256]]
        dx = q[:, None, 0] - p[None, :, 0]
        dy = q[:, None, 1] - p[None, :, 1]
        dz = q[:, None, 2] - p[None, :, 2]
        d2 = dx * dx + dy * dy
        d2 = d2 + dz * dz
        out[b:b + 256] = (d2 <= r2).sum(axis=1) - 1
    return out


def check_output(name, out, n, directed=None, max_count=None, min_count=None, lines=True,
                 passed=()):
    """NeighborCount sums, line count and passed arrays of one filter output."""
    counts = array(out, "NeighborCount")
    if not check(counts is not None, "%s: no NeighborCount" % name):
        return None
    check(out.GetNumberOfPoints() == n, "%s: %d points, expected %d" % (name, out.GetNumberOfPoints(), n))
    scalars = out.GetPointData().GetScalars()
    check(scalars is not None and scalars.GetName() == "NeighborCount",
          "%s: NeighborCount is not the active scalars" % name)
    total = int(counts.sum())
    if directed is not None:
        check(total == directed, "%s: sum(NeighborCount) = %d, reference %d" % (name, total, directed))
    if max_count is not None:
        check(int(counts.max()) == max_count, "%s: max %d, reference %d" % (name, counts.max(), max_count))
    if min_count is not None:
        check(int(counts.min()) == min_count, "%s: min %d, reference %d" % (name, counts.min(), min_count))
    expected_lines = total // 2 if lines else 0
    check(out.GetNumberOfLines() == expected_lines,
          "%s: %d lines, expected %d" % (name, out.GetNumberOfLines(), expected_lines))
    pc = field(out, "SPHNeighborsPairCount")
    check(pc is not None and int(pc) == total // 2, "%s: SPHNeighborsPairCount %s" % (name, pc))
    check(field(out, "SPHNeighborsBackend") in ("cpu", "glsl"),
          "%s: backend %s" % (name, field(out, "SPHNeighborsBackend")))
    for a in passed:
        check(out.GetPointData().GetArray(a) is not None, "%s: point array %s not passed" % (name, a))
    print("%s: N %d, directed pairs %d, min/mean/max %d / %.2f / %d, lines %d, radius %.9g, %s, %.4f s"
          % (name, n, total, counts.min(), counts.mean(), counts.max(), out.GetNumberOfLines(),
             field(out, "SPHNeighborsRadius"), field(out, "SPHNeighborsBackend"),
             field(out, "SPHNeighborsSearchSeconds")), flush=True)
    return counts

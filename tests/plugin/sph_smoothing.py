"""pvbatch test: per-particle smoothing lengths in SPH Neighbors.

  pvbatch sph_smoothing.py --plugin SPHNeighbors.so --shared-data DIR --work DIR

For each real frame of ../shared/data (SPlisHSPlasH, DualSPHysics fluid,
TrixiParticles 2-D), a copy is written with a varying h (the distance to each
particle's 12th nearest neighbour, times 0.5 .. 2 by position: h varies several
times over the frame) as .vtp (SaveData) and as H5Part (h5py), read back
through ParaView's XMLPolyDataReader / H5PartReader, and searched with
NeighborDefinition Gather, Scatter, Symmetric and Mean, inclusive and
StrictInequality, SupportFactor 1.5. Checked against a numpy brute force of
the definitions (R = K h, d2 = (dx*dx + dy*dy) + dz*dz in double): every
NeighborCount, every line (the unordered pairs related in either direction)
and its NeighborDirection (1: j in i's kernel, 2: i in j's, 3: both).
Also: the defaults (Fixed radius, not strict), a missing h array is an error,
and Fixed radius with StrictInequality. Exit 77 (skip) without the frames.
"""
import argparse
import os
import sys

sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))
import numpy as np  # noqa: E402
from paraview.simple import *  # noqa: E402,F401,F403
import sphnb_pvtest as t  # noqa: E402

ap = argparse.ArgumentParser()
ap.add_argument("--plugin", required=True)
ap.add_argument("--shared-data", default="")
ap.add_argument("--work", required=True)
a = ap.parse_args()
t.load_plugin(a.plugin, globals())
os.makedirs(a.work, exist_ok=True)
K = 1.5
DEFS = {1: "Gather", 2: "Scatter", 3: "Symmetric", 4: "Mean"}


def brute(p, h, definition, strict):
    """Counts, sorted line keys i * n + j (i < j) and their direction bits."""
    n = len(p)
    R = K * h
    counts = np.zeros(n, dtype=np.int64)
    keys, dirs = [], []
    cols = np.arange(n)
    le = np.less if strict else np.less_equal
    for b in range(0, n, 256):
        rows = np.arange(b, min(b + 256, n))
        q = p[rows]
        dx = q[:, None, 0] - p[None, :, 0]
        dy = q[:, None, 1] - p[None, :, 1]
        dz = q[:, None, 2] - p[None, :, 2]
        d2 = dx * dx + dy * dy
        d2 = d2 + dz * dz
        in_i = le(d2, (R[rows] * R[rows])[:, None])  # j in i's kernel
        in_j = le(d2, (R * R)[None, :])             # i in j's kernel
        if definition == 1:
            rel = in_i
        elif definition == 2:
            rel = in_j
        elif definition == 3:
            rel = in_i | in_j
        else:
            m = 0.5 * (R[rows][:, None] + R[None, :])
            rel = le(d2, m * m)
        self_ = rows[:, None] == cols[None, :]
        rel = rel & ~self_
        counts[rows] = rel.sum(axis=1)
        # unordered pairs i < j related either way: rel(i, j) or rel(j, i)
        # (rel(j, i) is the scatter of gather and vice versa; symmetric for the others)
        rel_back = {1: in_j, 2: in_i}.get(definition, rel) & ~self_
        upper = rows[:, None] < cols[None, :]
        ii, jj = np.nonzero((rel | rel_back) & upper)
        keys.append(rows[ii].astype(np.int64) * n + jj)
        dirs.append(in_i[ii, jj].astype(np.int64) + 2 * in_j[ii, jj].astype(np.int64))
    return counts, np.concatenate(keys), np.concatenate(dirs)


def lines_of(out):
    from vtkmodules.util.numpy_support import vtk_to_numpy
    n = out.GetNumberOfPoints()
    lines = out.GetLines()
    if lines is None or lines.GetNumberOfCells() == 0:
        return np.zeros(0, np.int64), np.zeros(0, np.int64)
    c = vtk_to_numpy(lines.GetConnectivityArray()).astype(np.int64).reshape(-1, 2)
    d = out.GetCellData().GetArray("NeighborDirection")
    if d is None:
        return c[:, 0] * n + c[:, 1], None
    d = vtk_to_numpy(d).astype(np.int64)[out.GetNumberOfVerts():]
    lo, hi = np.minimum(c[:, 0], c[:, 1]), np.maximum(c[:, 0], c[:, 1])
    # a line drawn (j, i) has its directions turned
    d = np.where(c[:, 0] > c[:, 1], (d & 1) * 2 + (d >> 1), d)
    order = np.argsort(lo * n + hi)
    return (lo * n + hi)[order], d[order]


def varying_h(p):
    """12th-neighbour distance times 0.5 .. 2 along x: varies several times."""
    try:
        from scipy.spatial import cKDTree
        dist = cKDTree(p).query(p, k=13)[0][:, 12]
    except ImportError:
        dist = np.empty(len(p))
        for b in range(0, len(p), 256):
            q = p[b:b + 256]
            d2 = ((q[:, None, :] - p[None, :, :]) ** 2).sum(axis=2)
            dist[b:b + 256] = np.sqrt(np.sort(d2, axis=1)[:, 12])
    x = p[:, 0]
    span = x.max() - x.min()
    return dist * (0.5 + 1.5 * (x - x.min()) / (span if span > 0 else 1.0))


def check_frame(name, src, p, h):
    f = SPHNeighbors(Input=src, SmoothingLengthArray="hvar", SupportFactor=K)
    t.check(f.NeighborDefinition == "Fixed radius" and f.StrictInequality == 0,
            "%s: defaults %r %r" % (name, f.NeighborDefinition, f.StrictInequality))
    for definition, label in DEFS.items():
        for strict in (0, 1):
            f.NeighborDefinition = label
            f.StrictInequality = strict
            out = t.fetch(f)
            tag = "%s %s%s" % (name, label, " strict" if strict else "")
            counts = t.array(out, "NeighborCount")
            ref, ref_keys, ref_dirs = brute(p, h, definition, strict)
            if not t.check(counts is not None and len(counts) == len(p), "%s: no NeighborCount" % tag):
                continue
            t.check(np.array_equal(counts, ref), "%s: %d counts differ from the brute force"
                    % (tag, int((counts != ref).sum())))
            keys, dirs = lines_of(out)
            t.check(np.array_equal(keys, ref_keys), "%s: %d lines, brute force %d pairs"
                    % (tag, len(keys), len(ref_keys)))
            t.check(dirs is not None and len(dirs) == len(ref_dirs) and np.array_equal(dirs, ref_dirs),
                    "%s: NeighborDirection differs" % tag)
            t.check(out.GetPointData().GetScalars().GetName() == "NeighborCount",
                    "%s: NeighborCount is not the active scalars" % tag)
            t.check(out.GetPointData().GetArray("hvar") is not None, "%s: hvar not passed" % tag)
            print("%s: %d particles, counts %d..%d (mean %.2f), %d lines, %s" % (
                tag, len(p), counts.min(), counts.max(), counts.mean(), len(keys),
                t.field(out, "SPHNeighborsRadiusSource")), flush=True)
    Delete(f)


def shared(rel):
    path = os.path.join(a.shared_data, rel)
    if not a.shared_data or not os.path.exists(path):
        t.skip("%s not found (set SPHNB_SHARED_DATA to the folder of real SPH frames)" % path)
    return path


frames = [("splishsplash", "splishsplash/dam_break_frame_23_24389_particles.vtk", LegacyVTKReader),
          ("dualsphysics", "dualsphysics/PartFluid_0060.vtk", LegacyVTKReader),
          ("trixiparticles", "trixiparticles/fluid_1_0.vtu", XMLUnstructuredGridReader)]
try:
    import h5py
except ImportError:
    h5py = None
for name, rel, reader in frames:
    path = shared(rel)
    src = reader(FileNames=[path]) if reader is LegacyVTKReader else reader(FileName=[path])
    data = t.fetch(src)
    p = t.points(data)
    if len(p) > 4000:  # the brute force is O(n^2): a spatial slab of the frame
        keep = np.argsort(p[:, 0])[:4000]
        p = p[np.sort(keep)]
    h = varying_h(p)
    # .vtp: points and the h array through SaveData / XMLPolyDataReader
    from vtkmodules.vtkCommonCore import vtkPoints
    from vtkmodules.vtkCommonDataModel import vtkPolyData
    from vtkmodules.util.numpy_support import numpy_to_vtk
    from vtkmodules.vtkIOXML import vtkXMLPolyDataWriter
    pd = vtkPolyData()
    pts = vtkPoints()
    pts.SetData(numpy_to_vtk(p.copy(), deep=True))
    pd.SetPoints(pts)
    arr = numpy_to_vtk(h.copy(), deep=True)
    arr.SetName("hvar")
    pd.GetPointData().AddArray(arr)
    vtp = os.path.join(a.work, "%s_hvar.vtp" % name)
    w = vtkXMLPolyDataWriter()
    w.SetFileName(vtp)
    w.SetInputData(pd)
    w.Write()
    check_frame(name + " (.vtp)", XMLPolyDataReader(FileName=[vtp]), p, h)
    if h5py is None:
        print("%s: python3-h5py missing, H5Part copy skipped" % name, flush=True)
        continue
    h5 = os.path.join(a.work, "%s_hvar.h5part" % name)
    with h5py.File(h5, "w") as fh:
        g = fh.create_group("Step#0")
        for i, c in enumerate("xyz"):
            g[c] = p[:, i]
        g["hvar"] = h
    check_frame(name + " (H5Part)", H5PartReader(FileName=h5), p, h)

# Fixed radius with StrictInequality on a lattice at spacing r: no neighbours.
g = np.stack(np.meshgrid(*[np.arange(5.0)] * 3, indexing="ij"), -1).reshape(-1, 3)
from vtkmodules.vtkCommonCore import vtkPoints  # noqa: E402
from vtkmodules.vtkCommonDataModel import vtkPolyData  # noqa: E402
from vtkmodules.util.numpy_support import numpy_to_vtk  # noqa: E402
lattice = vtkPolyData()
lp = vtkPoints()
lp.SetData(numpy_to_vtk(g, deep=True))
lattice.SetPoints(lp)
src = TrivialProducer()
src.GetClientSideObject().SetOutput(lattice)
f = SPHNeighbors(Input=src, Radius=1.0)
out = t.fetch(f)
t.check(int(t.array(out, "NeighborCount").sum()) == 2 * 3 * 4 * 25, "lattice: inclusive counts")
f.StrictInequality = 1
out = t.fetch(f)
t.check(int(t.array(out, "NeighborCount").sum()) == 0, "lattice: strict counts not 0")
# A definition without an h array: the filter's error, an empty output.
f.StrictInequality = 0
f.NeighborDefinition = "Gather"
out = t.fetch(f)
t.check(out.GetNumberOfPoints() == 0, "no h array: output not empty")
t.finish("smoothing")

"""pvbatch test: periodic boxes in SPH Neighbors (issue 15).

  pvbatch sph_periodic.py --plugin SPHNeighbors.so --work DIR

Random particles in a box far from the origin, read through a .vtp
(XMLPolyDataReader), searched fully periodic and as a channel periodic in x
only, against a numpy brute force over the nearest image: every NeighborCount,
every pair (by the particles it joins) each once; the output keeps the input's
points first, in their order; a pair across a face is drawn to an image point
after them (vtkGhostType DUPLICATEPOINT, ImageOf naming the particle, at the
particle's position moved by whole box lengths), so no line is longer than r;
the image points carry their particle's arrays. The default box (all 0) is the
input's bounds. A box with max <= min, or 2r > L: the filter's error, an empty
output, no crash.
"""
import argparse
import os
import sys

sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))
import numpy as np  # noqa: E402
from paraview.simple import *  # noqa: E402,F401,F403
import sphnb_pvtest as t  # noqa: E402
from vtkmodules.util.numpy_support import numpy_to_vtk, vtk_to_numpy  # noqa: E402

ap = argparse.ArgumentParser()
ap.add_argument("--plugin", required=True)
ap.add_argument("--work", required=True)
a = ap.parse_args()
t.load_plugin(a.plugin, globals())
os.makedirs(a.work, exist_ok=True)

rng = np.random.default_rng(15)
lo = np.array([10.0, -3.0, 100.0])
L = np.array([1.0, 0.8, 0.6])
n, r = 3000, 0.07
p = lo + rng.uniform(0, 1, (n, 3)) * L
p[0] = lo                  # on the low faces
p[1] = lo + L              # on the high faces: the same place as p[0]
box = [lo[0], lo[0] + L[0], lo[1], lo[1] + L[1], lo[2], lo[2] + L[2]]

from vtkmodules.vtkCommonCore import vtkPoints  # noqa: E402
from vtkmodules.vtkCommonDataModel import vtkPolyData  # noqa: E402
from vtkmodules.vtkIOXML import vtkXMLPolyDataWriter  # noqa: E402
pd = vtkPolyData()
pts = vtkPoints()
pts.SetData(numpy_to_vtk(p.copy(), deep=True))
pd.SetPoints(pts)
ids = numpy_to_vtk(np.arange(n, dtype=np.int64), deep=True)
ids.SetName("id")
pd.GetPointData().AddArray(ids)
vtp = os.path.join(a.work, "periodic_box.vtp")
w = vtkXMLPolyDataWriter()
w.SetFileName(vtp)
w.SetInputData(pd)
w.Write()
src = XMLPolyDataReader(FileName=[vtp])


def brute(axes):
    counts = np.zeros(n, dtype=np.int64)
    keys = []
    for b in range(0, n, 256):
        rows = np.arange(b, min(b + 256, n))
        d = p[rows][:, None, :] - p[None, :, :]
        for ax in range(3):
            if axes[ax]:
                dd = d[..., ax]
                up, down = dd + L[ax], dd - L[ax]
                dd = np.where(np.abs(up) < np.abs(dd), up, dd)
                dd = np.where(np.abs(down) < np.abs(dd), down, dd)
                d[..., ax] = dd
        d2 = d[..., 0] * d[..., 0] + d[..., 1] * d[..., 1]
        d2 = d2 + d[..., 2] * d[..., 2]
        near = (d2 <= r * r) & (rows[:, None] != np.arange(n)[None, :])
        counts[rows] = near.sum(axis=1)
        ii, jj = np.nonzero(near & (rows[:, None] < np.arange(n)[None, :]))
        keys.append(rows[ii].astype(np.int64) * n + jj)
    return counts, np.sort(np.concatenate(keys))


def check(name, f, axes):
    out = t.fetch(f)
    counts = t.array(out, "NeighborCount")
    if not t.check(counts is not None and out.GetNumberOfPoints() >= n, "%s: no output" % name):
        return
    ref, ref_keys = brute(axes)
    t.check(np.array_equal(counts[:n], ref), "%s: %d counts differ from the brute force"
            % (name, int((counts[:n] != ref).sum())))
    q = t.points(out)
    t.check(np.array_equal(q[:n], p), "%s: the input's points are not first, in order" % name)
    image_of = t.array(out, "ImageOf")
    ghost = t.array(out, "vtkGhostType")
    m = out.GetNumberOfPoints() - n
    t.check(image_of is not None and ghost is not None, "%s: ImageOf / vtkGhostType missing" % name)
    if image_of is None or ghost is None:
        return
    t.check(np.array_equal(image_of[:n], np.arange(n)) and (ghost[:n] == 0).all(),
            "%s: the input's points are flagged or misnamed" % name)
    t.check((ghost[n:] & 1).all(), "%s: image points not flagged DUPLICATEPOINT" % name)
    shift = (q[n:] - p[image_of[n:]]) / L
    t.check(np.allclose(shift, np.round(shift), atol=1e-9) and
            (np.round(shift)[:, [ax for ax in range(3) if not axes[ax]]] == 0).all(),
            "%s: image points are not moved by whole box lengths on periodic axes" % name)
    t.check(np.array_equal(t.array(out, "id")[n:], image_of[n:]),
            "%s: image points do not carry their particle's arrays" % name)
    c = vtk_to_numpy(out.GetLines().GetConnectivityArray()).astype(np.int64).reshape(-1, 2)
    length = np.sqrt(((q[c[:, 0]] - q[c[:, 1]]) ** 2).sum(axis=1))
    t.check(len(c) == 0 or length.max() <= r * (1 + 1e-12),
            "%s: a line is %.6g long, more than r" % (name, length.max() if len(c) else 0))
    ends = np.sort(image_of[c], axis=1)
    keys = np.sort(ends[:, 0] * n + ends[:, 1])
    t.check(np.array_equal(keys, ref_keys), "%s: %d lines, brute force %d pairs (or they differ)"
            % (name, len(keys), len(ref_keys)))
    print("%s: %d particles, %d pairs, %d across faces, %d image points" % (
        name, n, len(keys), int((c[:, 1] >= n).sum()), m), flush=True)


check("fully periodic", SPHNeighbors(Input=src, Radius=r, PeriodicAxes=[1, 1, 1], PeriodicBox=box),
      (1, 1, 1))
check("channel x", SPHNeighbors(Input=src, Radius=r, PeriodicAxes=[1, 0, 0], PeriodicBox=box),
      (1, 0, 0))
# the default box: the input's bounds (here the box itself: p[0], p[1] span it)
check("default box", SPHNeighbors(Input=src, Radius=r, PeriodicAxes=[1, 1, 1]), (1, 1, 1))
# bad boxes: the filter's error, an empty output
bad = box[:]
bad[1] = bad[0] - 1.0
out = t.fetch(SPHNeighbors(Input=src, Radius=r, PeriodicAxes=[1, 0, 0], PeriodicBox=bad))
t.check(out.GetNumberOfPoints() == 0, "max <= min: output not empty")
out = t.fetch(SPHNeighbors(Input=src, Radius=0.31, PeriodicAxes=[0, 0, 1], PeriodicBox=box))
t.check(out.GetNumberOfPoints() == 0, "2r > L: output not empty")
t.finish("periodic")

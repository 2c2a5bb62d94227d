"""pvbatch test: SPH Neighbors across the time steps of a .vtp file series.

Writes 3 steps with different particle positions, counts and smoothing
lengths, opens them as one series and checks every step (visited forwards,
then backwards) against a brute force: each step is recomputed, nothing stale.
"""
import argparse
import os
import sys

sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))
import numpy as np  # noqa: E402
from paraview.simple import *  # noqa: E402,F401,F403
import sphnb_pvtest as t  # noqa: E402
from vtkmodules.util.numpy_support import numpy_to_vtk  # noqa: E402
from vtkmodules.vtkCommonCore import vtkPoints  # noqa: E402
from vtkmodules.vtkCommonDataModel import vtkPolyData  # noqa: E402
from vtkmodules.vtkIOXML import vtkXMLPolyDataWriter  # noqa: E402

ap = argparse.ArgumentParser()
ap.add_argument("--plugin", required=True)
ap.add_argument("--work", default=".")
a = ap.parse_args()
t.load_plugin(a.plugin, globals())

folder = os.path.join(a.work, "timeseries")
os.makedirs(folder, exist_ok=True)
rng = np.random.default_rng(3)
steps = []
for k, (side, spacing, h) in enumerate([(10, 0.010, 0.011), (11, 0.013, 0.012), (9, 0.008, 0.009)]):
    g = np.stack(np.meshgrid(*[np.arange(side)] * 3, indexing="ij"), axis=-1).reshape(-1, 3)
    p = g * spacing + rng.uniform(-0.2 * spacing, 0.2 * spacing, size=g.shape)
    p = p[: len(p) - 7 * k]  # a different N per step
    pd = vtkPolyData()
    pts = vtkPoints()
    pts.SetData(numpy_to_vtk(np.ascontiguousarray(p), deep=True))
    pd.SetPoints(pts)
    harr = numpy_to_vtk(np.full(len(p), h), deep=True)
    harr.SetName("h")
    pd.GetPointData().AddArray(harr)
    step = numpy_to_vtk(np.full(len(p), k, dtype=np.int32), deep=True)
    step.SetName("step")
    pd.GetPointData().AddArray(step)
    path = os.path.join(folder, "series_%d.vtp" % k)
    w = vtkXMLPolyDataWriter()
    w.SetFileName(path)
    w.SetInputData(pd)
    t.check(w.Write() == 1, "cannot write %s" % path)
    steps.append((path, p, h))

reader = XMLPolyDataReader(FileName=[s[0] for s in steps])
times = list(reader.TimestepValues)
reader.UpdatePipeline(times[0])  # data information for the array domains
t.check(len(times) == 3, "series has time steps %r" % times)
fixed = SPHNeighbors(Input=reader, Radius=0.02)
auto = SPHNeighbors(Input=reader, Radius=0.0)  # radius = 2 x max h of each step
t.check(auto.SmoothingLengthArray == "None", "SmoothingLengthArray default %r" % auto.SmoothingLengthArray)
available = list(auto.GetProperty("SmoothingLengthArray").Available)
t.check("h" in available and "None" in available, "SmoothingLengthArray choices %r" % available)
named = SPHNeighbors(Input=reader, Radius=0.0, SmoothingLengthArray="h", SupportFactor=1.5)
for k in [0, 1, 2, 1, 0]:
    path, p, h = steps[k]
    out = t.fetch(fixed, times[k])
    ref = t.brute_counts(p, 0.02)
    counts = t.check_output("step %d r=0.02" % k, out, len(p), directed=int(ref.sum()),
                            max_count=int(ref.max()), passed=("h", "step"))
    if counts is not None:
        t.check(np.array_equal(counts, ref), "step %d: counts differ from brute force" % k)
        t.check(int(t.array(out, "step")[0]) == k, "step %d: stale point data" % k)
    out = t.fetch(named, times[k])
    t.check(t.field(out, "SPHNeighborsRadius") == 1.5 * h, "step %d: named h radius %r"
            % (k, t.field(out, "SPHNeighborsRadius")))
    out = t.fetch(auto, times[k])
    r = t.field(out, "SPHNeighborsRadius")
    t.check(r == 2 * h, "step %d: auto radius %r, expected %r" % (k, r, 2 * h))
    ref = t.brute_counts(p, 2 * h)
    counts = t.check_output("step %d auto" % k, out, len(p), directed=int(ref.sum()),
                            max_count=int(ref.max()))
    if counts is not None:
        t.check(np.array_equal(counts, ref), "step %d auto: counts differ from brute force" % k)
t.finish("sph_timeseries")

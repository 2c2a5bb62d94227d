"""Bad input into SPH Neighbors in pvbatch; the pipeline must stay usable.

    pvbatch pv_bad_input.py --plugin SPHNeighbors.so --helpers tests/plugin --work DIR

1. a vtkImageData (Wavelet) as input: refused (error or empty output), no crash;
2. the same filter proxy re-pointed at good particles with a good radius:
   exact NeighborCount (brute force) and one line per pair;
3. a NaN and an Inf position (.vtp through the XML reader): empty output,
   then the good file again: exact;
4. Radius -1 / 0 (automatic radius, a warning), an empty .vtp (0 points);
5. the good data once more at a second radius: exact.
Exit 0 pass, 1 fail (sphnb_pvtest helpers of tests/plugin).
"""
import argparse
import os
import sys

ap = argparse.ArgumentParser()
ap.add_argument("--plugin", required=True)
ap.add_argument("--helpers", required=True)
ap.add_argument("--work", required=True)
a = ap.parse_args()
sys.path.insert(0, a.helpers)
os.makedirs(a.work, exist_ok=True)

import numpy as np  # noqa: E402
import sphnb_pvtest as t  # noqa: E402
from paraview.simple import *  # noqa: E402,F401,F403
from vtkmodules.vtkCommonCore import vtkPoints  # noqa: E402
from vtkmodules.vtkCommonDataModel import vtkPolyData  # noqa: E402
from vtkmodules.vtkIOXML import vtkXMLPolyDataWriter  # noqa: E402

t.load_plugin(a.plugin, globals())


def write_vtp(name, pts):
    p = vtkPoints()
    p.SetDataTypeToDouble()
    for q in pts:
        p.InsertNextPoint(*q)
    pd = vtkPolyData()
    pd.SetPoints(p)
    w = vtkXMLPolyDataWriter()
    w.SetFileName(os.path.join(a.work, name))
    w.SetInputData(pd)
    w.Write()
    return os.path.join(a.work, name)


rng = np.random.default_rng(6)
good_pts = rng.random((800, 3))
good_pts[:8] = [(0, 0, 0), (0.1, 0, 0), (0, 0.1, 0), (0, 0, 0.1), (0.5, 0.5, 0.5), (0.5, 0.5, 0.5),
                (0.9, 0.9, 0.9), (0.9, 0.9, 1.0)]  # ties at r = 0.1, coincident points
bad_nan = good_pts.copy()
bad_nan[321, 1] = np.nan
bad_inf = good_pts.copy()
bad_inf[77, 2] = np.inf
good = XMLPolyDataReader(FileName=[write_vtp("good.vtp", good_pts)])
nan_reader = XMLPolyDataReader(FileName=[write_vtp("nan.vtp", bad_nan)])
inf_reader = XMLPolyDataReader(FileName=[write_vtp("inf.vtp", bad_inf)])
empty = XMLPolyDataReader(FileName=[write_vtp("empty.vtp", [])])


def run(f, label):
    try:
        return t.fetch(f)
    except Exception as e:  # a Python-level failure is a clear error too
        print("%s: exception %s" % (label, e), flush=True)
        return None


def expect_exact(f, r, label):
    f.Radius = r
    out = run(f, label)
    if not t.check(out is not None and out.GetNumberOfPoints() == len(good_pts),
                   "%s: no usable output" % label):
        return
    counts = t.array(out, "NeighborCount")
    ref = t.brute_counts(good_pts, r)
    t.check(counts is not None and np.array_equal(counts.astype(np.int64), ref),
            "%s: NeighborCount differs from the brute force" % label)
    t.check(out.GetNumberOfLines() == int(ref.sum()) // 2,
            "%s: %d lines, expected %d" % (label, out.GetNumberOfLines(), int(ref.sum()) // 2))
    print("%s: exact, %d pairs" % (label, int(ref.sum()) // 2), flush=True)


def expect_refused(f, label):
    out = run(f, label)
    t.check(out is None or out.GetNumberOfPoints() == 0,
            "%s: output has %s points" % (label, out and out.GetNumberOfPoints()))
    print("%s: refused (empty output), pipeline alive" % label, flush=True)


# 1. image data into the filter
wavelet = Wavelet()
try:
    f = SPHNeighbors(Input=wavelet, Radius=0.5)
    expect_refused(f, "vtkImageData input")
except Exception as e:
    print("vtkImageData input: refused at creation (%s)" % e, flush=True)
    f = SPHNeighbors(Input=good, Radius=0.1)

# 2. re-pointed at good particles
f.Input = good
expect_exact(f, 0.1, "good input after the image")

# 3. non-finite positions, then good again
for reader, label in ((nan_reader, "NaN position"), (inf_reader, "Inf position")):
    f.Input = reader
    f.Radius = 0.1
    expect_refused(f, label)
    f.Input = good
    expect_exact(f, 0.1, "good input after %s" % label)

# 4. automatic radius from a bad value, empty input
for r in (-1.0, 0.0):
    f.Radius = r
    out = run(f, "radius %g" % r)
    t.check(out is not None and out.GetNumberOfPoints() == len(good_pts),
            "radius %g: no output" % r)
    used = t.field(out, "SPHNeighborsRadius") if out is not None else None
    t.check(used is not None and used > 0, "radius %g: used radius %s" % (r, used))
    print("radius %g: automatic radius %s" % (r, used), flush=True)
f.Input = empty
f.Radius = 0.1
out = run(f, "empty input")
t.check(out is not None and out.GetNumberOfPoints() == 0, "empty input: output not empty")
print("empty input: 0 points, no error", flush=True)

# 5. good data at another radius
f.Input = good
expect_exact(f, 0.07, "good input, r = 0.07")
t.finish("pv_bad_input")

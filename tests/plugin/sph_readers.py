"""pvbatch test: SPH frames through ParaView's readers, then SPH Neighbors.

  pvbatch sph_readers.py --plugin SPHNeighbors.so --case CASE
          [--shared-data DIR] [--project-data DIR] [--work DIR]

CASE: splishsplash (legacy .vtk unstructured grid), dualsphysics (legacy .vtk
polydata), trixiparticles (.vtu), composite (DualSPHysics fluid + boundary
grouped into one multiblock), h5part (a 2-step H5Part file written with h5py,
radius from its h array), csv (data/dam_break_10k.csv through CSV Reader
+ Table To Points), vtp (the same particles written to .vtp and read back).
References: ../shared/data/README.md and data/README.md. Frames in the shared
folder are optional: exit 77 (skip) when absent.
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
ap.add_argument("--case", required=True)
ap.add_argument("--shared-data", default="")
ap.add_argument("--project-data", default="")
ap.add_argument("--work", default=".")
a = ap.parse_args()
t.load_plugin(a.plugin, globals())

# Bundled dataset (data/README.md): damBreak 10000, spacing 0.01, r = 0.02.
DAM = dict(n=10000, r=0.02, directed=260134, min_count=8, max_count=32)


def shared(rel):
    path = os.path.join(a.shared_data, rel)
    if not a.shared_data or not os.path.exists(path):
        t.skip("%s not found (set SPHNB_SHARED_DATA to the folder of real SPH frames)" % path)
    return path


def sample_brute_force(name, out, r, count=300):
    """Counts of a sample of particles against a numpy brute force."""
    p = t.points(out)
    counts = t.array(out, "NeighborCount")
    rows = np.linspace(0, len(p) - 1, min(count, len(p))).astype(np.int64)
    ref = t.brute_counts(p, r, rows)
    bad = np.nonzero(ref != counts[rows])[0]
    t.check(len(bad) == 0, "%s: %d of %d sampled counts differ from brute force (first: particle %s)"
            % (name, len(bad), len(rows), rows[bad[:1]]))


case = a.case
if case == "splishsplash":
    src = LegacyVTKReader(FileNames=[shared("splishsplash/dam_break_frame_23_24389_particles.vtk")])
    f = SPHNeighbors(Input=src, Radius=0.1)
    out = t.fetch(f)
    t.check(f.Radius == 0.1, "Radius property is %r" % f.Radius)
    t.check(t.field(out, "SPHNeighborsRadius") == 0.1, "radius used %r" % t.field(out, "SPHNeighborsRadius"))
    t.check_output(case, out, 24389, directed=828506, max_count=48, passed=("id", "velocity"))
    sample_brute_force(case, out, 0.1)
elif case == "dualsphysics":
    src = LegacyVTKReader(FileNames=[shared("dualsphysics/PartFluid_0060.vtk")])
    f = SPHNeighbors(Input=src, Radius=0.034641)
    out = t.fetch(f)
    t.check_output(case, out, 592, directed=46468, max_count=176, passed=("Idp", "Vel", "Rhop"))
    f.GenerateLines = 0
    out = t.fetch(f)
    t.check_output(case + " counts only", out, 592, directed=46468, max_count=176, lines=False)
elif case == "trixiparticles":
    src = XMLUnstructuredGridReader(FileName=[shared("trixiparticles/fluid_1_0.vtu")])
    f = SPHNeighbors(Input=src, Radius=0.048)
    out = t.fetch(f)
    t.check_output(case, out, 1250, directed=23370, max_count=20, passed=("velocity", "density", "pressure"))
    sample_brute_force(case, out, 0.048)
elif case == "composite":
    fluid = LegacyVTKReader(FileNames=[shared("dualsphysics/PartFluid_0060.vtk")])
    bound = LegacyVTKReader(FileNames=[shared("dualsphysics/PartBound_0060.vtk")])
    group = GroupDatasets(Input=[fluid, bound])
    f = SPHNeighbors(Input=group, Radius=0.034641)
    out = t.fetch(f)
    t.check(out.IsA("vtkPolyData"), "composite: output is a %s" % out.GetClassName())
    pf, pb = t.points(t.fetch(fluid)), t.points(t.fetch(bound))
    allp = np.concatenate([pf, pb])
    ref = t.brute_counts(allp, 0.034641)
    counts = t.check_output(case, out, len(allp), directed=int(ref.sum()), max_count=int(ref.max()),
                            passed=("Idp", "Vel"))
    if counts is not None:
        t.check(np.array_equal(counts, ref), "composite: counts differ from brute force")
        t.check(np.array_equal(t.points(out), allp), "composite: points not fluid then boundary")
elif case == "h5part":
    # An H5Part series (Step#0, Step#1; x y z, smoothing length h, id) written
    # here with h5py; Radius 0 takes 2 x max h of each step.
    try:
        import h5py
    except ImportError:
        t.skip("python3-h5py is not installed: cannot write the H5Part test file")
    os.makedirs(a.work, exist_ok=True)
    path = os.path.join(a.work, "sph_test.h5part")
    rng = np.random.default_rng(11)
    steps = []
    with h5py.File(path, "w") as h5:
        for k in range(2):
            g = h5.create_group("Step#%d" % k)
            p = rng.uniform(0.0, 0.12, size=(1500 - 200 * k, 3))
            h = 0.005 + 0.0015 * k
            for i, c in enumerate("xyz"):
                g[c] = p[:, i]
            g["h"] = np.full(len(p), h)
            g["id"] = np.arange(len(p), dtype=np.int64)
            steps.append((p, h))
    src = H5PartReader(FileName=path)
    times = list(src.TimestepValues)
    t.check(len(times) == 2, "H5Part time steps %r" % times)
    f = SPHNeighbors(Input=src)  # Radius 0 (the default)
    for k in (0, 1, 0):
        p, h = steps[k]
        out = t.fetch(f, times[k])
        r = t.field(out, "SPHNeighborsRadius")
        t.check(r == 2 * h, "h5part step %d: radius %r, expected 2 x h = %r" % (k, r, 2 * h))
        t.check("max(h)" in (t.field(out, "SPHNeighborsRadiusSource") or ""),
                "h5part step %d: source %r" % (k, t.field(out, "SPHNeighborsRadiusSource")))
        ref = t.brute_counts(p, 2 * h)
        counts = t.check_output("h5part step %d" % k, out, len(p), directed=int(ref.sum()),
                                max_count=int(ref.max()), passed=("h", "id"))
        if counts is not None:
            t.check(np.array_equal(counts, ref), "h5part step %d: counts differ" % k)
elif case in ("csv", "vtp"):
    csv_path = os.path.join(a.project_data, "dam_break_10k.csv")
    if not os.path.exists(csv_path):
        t.check(False, "%s missing (bundled dataset)" % csv_path)
        t.finish(case)
    table = CSVReader(FileName=[csv_path])
    src = TableToPoints(Input=table, XColumn="x", YColumn="y", ZColumn="z")
    if case == "vtp":
        os.makedirs(a.work, exist_ok=True)
        vtp = os.path.join(a.work, "dam_break_10k_test.vtp")
        SaveData(vtp, proxy=src)
        src = XMLPolyDataReader(FileName=[vtp])
    f = SPHNeighbors(Input=src, Radius=DAM["r"])
    out = t.fetch(f)
    t.check_output(case, out, DAM["n"], DAM["directed"], DAM["max_count"], DAM["min_count"])
    sample_brute_force(case, out, DAM["r"])
    f.GenerateLines = 0
    out = t.fetch(f)
    t.check_output(case + " counts only", out, DAM["n"], DAM["directed"], DAM["max_count"],
                   DAM["min_count"], lines=False)
    # Radius 0: twice the median nearest-neighbour distance (spacing 0.01).
    f.GenerateLines = 1
    f.Radius = 0
    out = t.fetch(f)
    r = t.field(out, "SPHNeighborsRadius")
    src_txt = t.field(out, "SPHNeighborsRadiusSource") or ""
    t.check(r is not None and 0.016 < r < 0.022, "%s auto: radius %r" % (case, r))
    t.check("median" in src_txt, "%s auto: source %r" % (case, src_txt))
    if r:
        t.check_output(case + " auto radius", out, DAM["n"])
        sample_brute_force(case + " auto radius", out, r, count=500)
else:
    t.check(False, "unknown case %s" % case)
t.finish("sph_readers " + case)

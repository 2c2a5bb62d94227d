"""pvbatch test: point sets of SPH Neighbors on the DualSPHysics frames.

  pvbatch sph_point_sets.py --plugin SPHNeighbors.so --shared-data DIR

PartFluid_0060.vtk (592 fluid particles) and PartBound_0060.vtk (2,193
boundary particles, Type 0 / 1) at r = 0.034641, searched
  A. grouped (GroupDatasets, blocks named after the files), One set per block:
     boundary -> boundary off by default (the block name says "Bound");
     "All"; "0:0" (fluid alone: 46,468 directed pairs, ../shared/data/README.md);
     grouped as a vtkPartitionedDataSetCollection too;
  B. as two inputs (no names: DualSPHysics' Type array marks the boundary);
  C. as one merged data set with a set-id array (Type: sets 3, 0, 1), then
     with a mask array (Idp % 4, 0 = inactive).
Every case is checked against a numpy brute force applying the same rules
(counts, and the lines pair by pair). Exit 77 (skip) without the frames.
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
a = ap.parse_args()

R = 0.034641
FLUID_DIRECTED, FLUID_MAX = 46468, 176  # ../shared/data/README.md, fluid alone


def shared(rel):
    path = os.path.join(a.shared_data, rel)
    if not a.shared_data or not os.path.exists(path):
        t.skip("%s not found (set SPHNB_SHARED_DATA to the folder of real SPH frames)" % path)
    return path


fluid_path = shared("dualsphysics/PartFluid_0060.vtk")
bound_path = shared("dualsphysics/PartBound_0060.vtk")
t.load_plugin(a.plugin, globals())


def brute_sets(p, r, sets, active, mask=None):
    """Counts and sorted pairs (i < j) under the rules of sphnb_search_sets():
    i counts j when active[sets[i], sets[j]] and both are unmasked; a pair is
    listed when active in either direction. Distances as sphnb.h defines them."""
    p = np.asarray(p, dtype=np.float64)
    n = len(p)
    on = np.ones(n, dtype=bool) if mask is None else np.asarray(mask, dtype=bool)
    counts = np.zeros(n, dtype=np.int64)
    keys = []
    r2 = r * r
    cols = np.arange(n)
    for b in range(0, n, 256):
        rows = np.arange(b, min(b + 256, n))
        q = p[rows]
        dx = q[:, None, 0] - p[None, :, 0]
        dy = q[:, None, 1] - p[None, :, 1]
        dz = q[:, None, 2] - p[None, :, 2]
        d2 = dx * dx + dy * dy
        d2 = d2 + dz * dz
        near = (d2 <= r2) & (rows[:, None] != cols[None, :]) & on[rows, None] & on[None, :]
        ij = near & active[sets[rows]][:, sets]
        ji = near & active[sets][:, sets[rows]].T
        counts[rows] = ij.sum(axis=1)
        ii, jj = np.nonzero((ij | ji) & (rows[:, None] < cols[None, :]))
        keys.append(rows[ii].astype(np.int64) * n + jj)
    return counts, np.concatenate(keys)  # row-major: sorted by i then j


def line_keys(out):
    from vtkmodules.util.numpy_support import vtk_to_numpy
    lines = out.GetLines()
    if lines is None or lines.GetNumberOfCells() == 0:
        return np.zeros(0, dtype=np.int64)
    c = vtk_to_numpy(lines.GetConnectivityArray()).astype(np.int64).reshape(-1, 2)
    if (c[:, 0] >= c[:, 1]).any():
        return np.full(1, -1, dtype=np.int64)  # a line that is not (i, j), i < j
    return np.sort(c[:, 0] * out.GetNumberOfPoints() + c[:, 1])  # lines come in any order


def field_pairs(out):
    from vtkmodules.util.numpy_support import vtk_to_numpy
    arr = out.GetFieldData().GetArray("SPHNeighborsActivePairs")
    return None if arr is None else [tuple(int(v) for v in row) for row in vtk_to_numpy(arr).reshape(-1, 2)]


def check_case(name, f, p, sets, active, mask=None, pairs=None, set_ids=None):
    out = t.fetch(f)
    ref, ref_keys = brute_sets(p, R, sets, active, mask)
    counts = t.array(out, "NeighborCount")
    if not t.check(counts is not None and len(counts) == len(p), "%s: NeighborCount missing" % name):
        return out, ref
    scalars = out.GetPointData().GetScalars()
    t.check(scalars is not None and scalars.GetName() == "NeighborCount",
            "%s: NeighborCount is not the active scalars" % name)
    for arr in ("Idp", "Vel", "Rhop", "Type"):
        t.check(out.GetPointData().GetArray(arr) is not None, "%s: point array %s not passed" % (name, arr))
    # Both backends take sets, tables and masks (Auto picks one).
    t.check(t.field(out, "SPHNeighborsBackend") in ("cpu", "glsl"),
            "%s: backend %s" % (name, t.field(out, "SPHNeighborsBackend")))
    t.check(np.array_equal(counts, ref), "%s: %d counts differ from the brute force"
            % (name, int((counts != ref).sum())))
    keys = line_keys(out)
    t.check(np.array_equal(keys, ref_keys), "%s: %d lines, brute force %d pairs (or they differ)"
            % (name, len(keys), len(ref_keys)))
    pc = t.field(out, "SPHNeighborsPairCount")
    t.check(pc is not None and int(pc) == len(ref_keys), "%s: SPHNeighborsPairCount %s" % (name, pc))
    if pairs is not None:
        t.check(field_pairs(out) == pairs, "%s: active pairs %s, expected %s" % (name, field_pairs(out), pairs))
    if set_ids is not None:
        ps = t.array(out, "PointSet")
        t.check(ps is not None and np.array_equal(ps, set_ids), "%s: PointSet array" % name)
    print("%s: directed %d, max %d, lines %d; %s" % (name, counts.sum(), counts.max(), len(keys),
                                                    t.field(out, "SPHNeighborsPointSetsSummary")), flush=True)
    return out, ref


# The GUI names readers after their files; GroupDatasets names the blocks so.
fluid = LegacyVTKReader(registrationName="PartFluid_0060.vtk", FileNames=[fluid_path])
bound = LegacyVTKReader(registrationName="PartBound_0060.vtk", FileNames=[bound_path])
pf, pb = t.points(t.fetch(fluid)), t.points(t.fetch(bound))
nf, nb = len(pf), len(pb)
t.check((nf, nb) == (592, 2193), "frames hold %d + %d particles" % (nf, nb))
p = np.concatenate([pf, pb])
blocks = np.repeat([0, 1], [nf, nb])
no_bb = np.array([[1, 1], [1, 0]], dtype=bool)
every = np.ones((2, 2), dtype=bool)

# A. Grouped, one set per block.
group = GroupDatasets(Input=[fluid, bound])
f = SPHNeighbors(Input=group, Radius=R, PointSets="One set per block")
t.check(f.ActivePairs == "Auto" and f.MaskArray == "None", "defaults %r %r" % (f.ActivePairs, f.MaskArray))
out, ref_auto = check_case("grouped, Auto", f, p, blocks, no_bb, pairs=[(0, 0), (0, 1), (1, 0)],
                           set_ids=blocks)
names = out.GetFieldData().GetAbstractArray("SPHNeighborsSetBoundary")
t.check(names is not None and names.GetValue(0) == "" and names.GetValue(1) == "block name",
        "grouped: boundary reasons")
t.check(int(ref_auto[nf:].sum()) > 0 and int(ref_auto[:nf].sum()) > FLUID_DIRECTED,
        "grouped: degenerate reference")
# The figures plugin/README.md quotes (from the brute force).
t.check(int(ref_auto.sum()) == 71138, "Auto: %d directed, README says 71,138" % ref_auto.sum())
f.ActivePairs = "All"
_, ref_all = check_case("grouped, All", f, p, blocks, every, pairs=[(0, 0), (0, 1), (1, 0), (1, 1)])
t.check(np.array_equal(ref_all, t.brute_counts(p, R)), "rule brute force differs from plain brute force")
t.check(int(ref_all.sum()) == 149178, "All: %d directed, README says 149,178" % ref_all.sum())
f.ActivePairs = "0:0"
out, ref = check_case("grouped, 0:0 (fluid alone)", f, p, blocks, np.array([[1, 0], [0, 0]], dtype=bool),
                      pairs=[(0, 0)])
counts = t.array(out, "NeighborCount")
t.check(int(counts.sum()) == FLUID_DIRECTED and int(counts[:nf].max()) == FLUID_MAX,
        "fluid alone: %d directed pairs, max %d; README: %d, %d"
        % (counts.sum(), counts[:nf].max(), FLUID_DIRECTED, FLUID_MAX))
t.check(not counts[nf:].any(), "fluid alone: boundary particles have neighbours")

# The same grouped as a vtkPartitionedDataSetCollection (names on its partitioned data sets).
pdc = GroupDatasets(Input=[fluid, bound], OutputType="vtkPartitionedDataSetCollection")
fp = SPHNeighbors(Input=pdc, Radius=R, PointSets="One set per block")
out, _ = check_case("partitioned collection, Auto", fp, p, blocks, no_bb, pairs=[(0, 0), (0, 1), (1, 0)],
                    set_ids=blocks)
names = out.GetFieldData().GetAbstractArray("SPHNeighborsSetNames")
t.check(names is not None and names.GetValue(1) == "PartBound_0060.vtk", "partitioned collection: names")

# B. Two inputs: the Type array (fluid 3, boundary 0 / 1) tells them apart.
f2 = SPHNeighbors(Input=[fluid, bound], Radius=R, PointSets="One set per block")
out, _ = check_case("two inputs, Auto", f2, p, blocks, no_bb, pairs=[(0, 0), (0, 1), (1, 0)], set_ids=blocks)
reasons = out.GetFieldData().GetAbstractArray("SPHNeighborsSetBoundary")
t.check(reasons is not None and reasons.GetValue(1) == "Type 0/1", "two inputs: boundary reason")
f2.PointSets = "All as one set"
out = t.fetch(f2)
t.check_output("two inputs, all as one set", out, len(p), directed=int(ref_all.sum()))

# C. One data set with a set-id array (Auto picks Type: 3 fluid, 0 fixed, 1 moving).
merged = MergeBlocks(Input=group)
typ = t.array(t.fetch(merged), "Type").astype(np.int64)
ids = [3, 0, 1]  # order of first appearance
idx = np.array([ids.index(v) for v in typ])
no_bb3 = np.array([[1, 1, 1], [1, 0, 0], [1, 0, 0]], dtype=bool)
f3 = SPHNeighbors(Input=merged, Radius=R, PointSets="Set id array")
t.check(f3.SetIdArray == "Auto", "SetIdArray default %r" % f3.SetIdArray)
_, ref3 = check_case("set-id array Type", f3, p, idx, no_bb3,
                     pairs=[(3, 3), (3, 0), (3, 1), (0, 3), (1, 3)], set_ids=typ)
t.check(np.array_equal(ref3, ref_auto), "Type sets and blocks give different references")
f3.ActivePairs = "3:*"
check_case("set-id array, 3:*", f3, p, idx, np.array([[1, 1, 1], [0, 0, 0], [0, 0, 0]], dtype=bool))
# A mask: Idp % 4, 0 = neither query nor candidate.
calc = Calculator(Input=merged, ResultArrayName="active", Function="Idp % 4")
idp = t.array(t.fetch(merged), "Idp").astype(np.int64)
mask = (idp % 4) != 0
t.check(np.array_equal(t.array(t.fetch(calc), "active") != 0, mask), "Calculator mask")
f4 = SPHNeighbors(Input=calc, Radius=R, PointSets="Set id array", SetIdArray="Type", MaskArray="active")
out, ref4 = check_case("set-id array + mask", f4, p, idx, no_bb3, mask=mask, set_ids=typ)
t.check(not t.array(out, "NeighborCount")[~mask].any(), "masked particles have neighbours")
t.finish("sph_point_sets")

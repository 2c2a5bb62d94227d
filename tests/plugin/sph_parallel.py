"""pvbatch test: SPH Neighbors on N MPI ranks gives the serial answer (issue 16).

  pvbatch sph_parallel.py --plugin SPHNeighbors.so --group GROUP --work DIR \\
          --reference FILE.npz [--verdict FILE] [--connect HOST:PORT]
          [--project-data DIR] [--shared-data DIR]

Run once serially, it writes the reference FILE.npz (and the input files the
group needs) and exits 0 / 1 / 77; run under `mpirun -np N pvbatch`, or by
pvpython connected (--connect) to `mpirun -np N pvserver`, it compares
against it and writes "pass ..." or "fail ..." to the --verdict file (its
exit status says nothing). Run by sph_mpi.py, which does all. Each case
builds the same pipeline in both runs; from the gathered output (servermanager.Fetch appends every rank's polydata,
ghosts included) it compares, by a particle identity array:
  - NeighborCount of the non-ghost points, every particle owned exactly once;
  - the pairs of the non-ghost lines as identity pairs, each exactly once;
  - the ghost points' NeighborCount (their owner's), GlobalIds present and
    unique among the non-ghost points, the radius.
GROUP bundled (data/dam_break_10k.csv, r = 0.02):
  spatial    GenerateIds + DistributePoints (a spatial partition)
  spatial-counts  the same with GenerateLines off (NeighborCount only)
  spatial-glsl    the same on the GLSL backend, each rank its own context
                  (skipped when the serial run finds no GLSL backend)
  h5part     an H5Part file written here (index partition by the reader),
             Radius 0 from its h array (2 x max h), GlobalIds absent
  h5part-gather   the same with NeighborDefinition Gather on its varying h
  spatial-symmetric  the spatial partition with a varying h (Calculator),
             NeighborDefinition Symmetric
  spatial-periodic   periodic in x and y in the default box (the bounds of
             all ranks' points): lines across the faces to image points
  spatial-periodic-z periodic in z in a given box just larger than the
             particles, with a varying h (NeighborDefinition Gather)
  pvtp       a 3-piece .pvtp written here (index partition, the middle piece
             empty: an empty rank at -np 3), GlobalIds present in the file
  pvtp-auto  the same with Radius 0 and no h: the spacing estimate samples
             the serial particles (GlobalIds in serial order): exact
  spatial-auto  Radius 0 after Distribute Points: only the radius, within 2 %
  one-rank   no redistribution: rank 0 holds everything, the others nothing;
             Radius 0 from the spacing estimate
  error      the same input with a missing MaskArray: rank 0 fails, the
             empty ranks would not; all stop, nobody hangs, output empty
  ghost-input  SPH Neighbors of a spatial SPH Neighbors output: its ghost
             points make a clear error under MPI (works serially)
GROUP frames (../shared/data, skip when absent):
  dualsphysics-type   fluid + boundary merged, spatial partition, set-id
                      array Type: boundary -> boundary off (Auto)
  dualsphysics-mask   the same with a mask (Idp % 4, 0 = inactive)
  dualsphysics-blocks fluid + boundary grouped (One set per block) on rank 0
  dualsphysics-spread-blocks  the fluid on rank 0 and the boundary spread,
                      grouped: the fluid block is empty on the other ranks,
                      the boundary told by Type 0/1
  splishsplash        spatial partition, r = 0.1
  trixiparticles      spatial partition of a 2D lattice-like frame, r = 0.048
"""
import argparse
import os
import sys

sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))
import numpy as np  # noqa: E402
from paraview import servermanager  # noqa: E402
from paraview.simple import *  # noqa: E402,F401,F403
import sphnb_pvtest as t  # noqa: E402

ap = argparse.ArgumentParser()
ap.add_argument("--plugin", required=True)
ap.add_argument("--group", required=True, choices=("bundled", "frames"))
ap.add_argument("--work", required=True)
ap.add_argument("--reference", required=True)
ap.add_argument("--verdict", default="")
ap.add_argument("--connect", default="", help="HOST:PORT of a pvserver")
ap.add_argument("--project-data", default="")
ap.add_argument("--shared-data", default="")
a = ap.parse_args()

if a.connect:
    host, port = a.connect.rsplit(":", 1)
    Connect(host, int(port))
    ranks = servermanager.ActiveConnection.GetNumberOfDataPartitions()
else:
    ranks = servermanager.vtkProcessModule.GetProcessModule().GetNumberOfLocalPartitions()
serial = ranks == 1
os.makedirs(a.work, exist_ok=True)
if a.connect:
    LoadPlugin(a.plugin, remote=True, ns=globals())
else:
    t.load_plugin(a.plugin, globals())


def shared(rel):
    path = os.path.join(a.shared_data, rel)
    if not a.shared_data or not os.path.exists(path):
        t.skip("%s not found (set SPHNB_SHARED_DATA to the folder of real SPH frames)" % path)
    return path


def dam_points():
    path = os.path.join(a.project_data, "dam_break_10k.csv")
    if not os.path.exists(path):
        t.check(False, "%s missing (bundled dataset)" % path)
        t.finish("sph_parallel")
    table = CSVReader(FileName=[path])
    return TableToPoints(Input=table, XColumn="x", YColumn="y", ZColumn="z")


def write_h5part(path):
    """The dam break with a varying h (max 0.0105 at one particle) and an id."""
    import h5py
    p = np.loadtxt(os.path.join(a.project_data, "dam_break_10k.csv"), delimiter=",", skiprows=1)
    h = np.full(len(p), 0.01)
    h[7777] = 0.0105
    with h5py.File(path, "w") as f:
        g = f.create_group("Step#0")
        for i, c in enumerate("xyz"):
            g[c] = p[:, i]
        g["h"] = h
        g["id"] = np.arange(len(p), dtype=np.int64)
        # a smoothing length that varies 2x along x, for NeighborDefinition
        x = p[:, 0]
        g["hvar"] = 0.007 + 0.007 * (x - x.min()) / (x.max() - x.min())


def write_pvtp(folder, cuts):
    """The dam break as pieces [0, cuts[0]), [cuts[0], cuts[1]), ... of a .pvtp,
    with the point arrays Ids and GlobalIds (the GlobalIds attribute)."""
    from vtkmodules.util.numpy_support import numpy_to_vtk
    from vtkmodules.vtkCommonCore import vtkPoints
    from vtkmodules.vtkCommonDataModel import vtkPolyData
    from vtkmodules.vtkIOXML import vtkXMLPolyDataWriter
    p = np.loadtxt(os.path.join(a.project_data, "dam_break_10k.csv"), delimiter=",", skiprows=1)
    bounds = [0] + list(cuts) + [len(p)]
    pieces = []
    for k in range(len(bounds) - 1):
        b, e = bounds[k], bounds[k + 1]
        pd = vtkPolyData()
        pts = vtkPoints()
        pts.SetData(numpy_to_vtk(np.ascontiguousarray(p[b:e].astype(np.float32)), deep=1))
        pd.SetPoints(pts)
        for name in ("Ids", "GlobalIds"):
            arr = numpy_to_vtk(np.arange(b, e, dtype=np.int64), deep=1)
            arr.SetName(name)
            pd.GetPointData().AddArray(arr)
        pd.GetPointData().SetGlobalIds(pd.GetPointData().GetArray("GlobalIds"))
        name = "dam_piece_%d.vtp" % k
        w = vtkXMLPolyDataWriter()
        w.SetFileName(os.path.join(folder, name))
        w.SetInputData(pd)
        w.Write()
        pieces.append('    <Piece Source="%s"/>' % name)
    path = os.path.join(folder, "dam_pieces.pvtp")
    with open(path, "w") as f:
        f.write('<?xml version="1.0"?>\n<VTKFile type="PPolyData" version="0.1" '
                'byte_order="LittleEndian" header_type="UInt64">\n  <PPolyData GhostLevel="0">\n'
                '    <PPointData GlobalIds="GlobalIds">\n'
                '      <PDataArray type="Int64" Name="Ids"/>\n'
                '      <PDataArray type="Int64" Name="GlobalIds"/>\n    </PPointData>\n'
                '    <PPoints>\n      <PDataArray type="Float32" NumberOfComponents="3"/>\n'
                '    </PPoints>\n%s\n  </PPolyData>\n</VTKFile>\n' % "\n".join(pieces))
    return path


FAILS, FAILS_ON_RANKS = "(fails)", "(fails on several ranks)"
# Cases whose radius may differ a little from serial: only that is compared.
RADIUS_CLOSE = {"spatial-auto": 0.02}


def cases():
    """(name, filter proxy, identity array) of the group, inputs written in
    the serial run."""
    if a.group == "bundled":
        src = dam_points()
        spatial = DistributePoints(Input=GenerateIds(Input=src))
        yield "spatial", SPHNeighbors(Input=spatial, Radius=0.02), "PointIds"
        yield ("spatial-counts", SPHNeighbors(Input=spatial, Radius=0.02, GenerateLines=0),
               "PointIds")
        yield "spatial-glsl", SPHNeighbors(Input=spatial, Radius=0.02, Backend="GLSL"), "PointIds"
        h5 = os.path.join(a.work, "dam_break.h5part")
        if serial:
            try:
                write_h5part(h5)
            except ImportError:
                t.skip("python3-h5py is not installed: cannot write the H5Part test file")
        yield "h5part", SPHNeighbors(Input=H5PartReader(FileName=h5)), "id"
        # Per-particle kernel radii: the halo reaches the largest R of all
        # ranks, and the halo particles bring their h along.
        yield ("h5part-gather", SPHNeighbors(Input=H5PartReader(FileName=h5), SupportFactor=1.5,
                                             SmoothingLengthArray="hvar",
                                             NeighborDefinition="Gather"), "id")
        # from the id, not the coordinates (the same value on every partition)
        hvar = Calculator(Input=spatial, ResultArrayName="hvar", Function="0.007+0.0000007*PointIds")
        yield ("spatial-symmetric", SPHNeighbors(Input=hvar, SupportFactor=1.5,
                                                 SmoothingLengthArray="hvar",
                                                 NeighborDefinition="Symmetric"), "PointIds")
        # Periodic boxes: the halo reaches across the faces (sent as they are;
        # each rank's search takes the nearest image), lines across a face
        # end at image points on every rank as serially.
        yield ("spatial-periodic", SPHNeighbors(Input=spatial, Radius=0.02, PeriodicAxes=[1, 1, 0]),
               "PointIds")
        yield ("spatial-periodic-z", SPHNeighbors(Input=hvar, SupportFactor=1.5,
                                                  SmoothingLengthArray="hvar",
                                                  NeighborDefinition="Gather",
                                                  PeriodicAxes=[0, 0, 1],
                                                  PeriodicBox=[-1, 1, -1, 1, -0.0011, 0.1511]),
               "PointIds")
        if serial:
            write_pvtp(a.work, (4000, 4000))
        pvtp = OpenDataFile(os.path.join(a.work, "dam_pieces.pvtp"))
        yield "pvtp", SPHNeighbors(Input=pvtp, Radius=0.02), "Ids"
        # Radius 0, no h: with GlobalIds in the serial order the spacing
        # estimate samples the serial particles (exact); after Distribute
        # Points (GlobalIds generated rank after rank) it samples others.
        yield "pvtp-auto", SPHNeighbors(Input=pvtp), "Ids"
        yield "spatial-auto", SPHNeighbors(Input=spatial), "PointIds"
        yield "one-rank", SPHNeighbors(Input=GenerateIds(Input=src)), "PointIds"
        # Rank 0 fails (no such mask array), the empty ranks have nothing to
        # check: all must stop, nobody hang, the output is empty.
        yield "error", SPHNeighbors(Input=src, Radius=0.02, MaskArray="no such array"), FAILS
        # An input with ghost points (a first search's output) cannot be
        # searched on several ranks: a clear error on each, no hang.
        first = SPHNeighbors(Input=spatial, Radius=0.02)
        yield "ghost-input", SPHNeighbors(Input=first, Radius=0.02), FAILS_ON_RANKS
    else:
        fluid = LegacyVTKReader(registrationName="PartFluid_0060.vtk",
                                FileNames=[shared("dualsphysics/PartFluid_0060.vtk")])
        bound = LegacyVTKReader(registrationName="PartBound_0060.vtk",
                                FileNames=[shared("dualsphysics/PartBound_0060.vtk")])
        group = GroupDatasets(Input=[fluid, bound])
        calc = Calculator(Input=MergeBlocks(Input=group), ResultArrayName="active",
                          Function="Idp % 4")
        spread = DistributePoints(Input=calc)
        r = 0.034641
        yield ("dualsphysics-type", SPHNeighbors(Input=spread, Radius=r, PointSets="Set id array"),
               "Idp")
        yield ("dualsphysics-mask", SPHNeighbors(Input=spread, Radius=r, PointSets="Set id array",
                                                 SetIdArray="Type", MaskArray="active"), "Idp")
        yield ("dualsphysics-blocks", SPHNeighbors(Input=group, Radius=r,
                                                   PointSets="One set per block"), "Idp")
        # The fluid on rank 0, the boundary spread: the fluid block is empty
        # on the other ranks (their first set is block 1); Type 0/1, not the
        # name, marks the boundary block.
        spread_blocks = GroupDatasets(Input=[fluid, DistributePoints(Input=bound)])
        yield ("dualsphysics-spread-blocks", SPHNeighbors(Input=spread_blocks, Radius=r,
                                                          PointSets="One set per block"), "Idp")
        frame = "splishsplash/dam_break_frame_23_24389_particles.vtk"
        splash = LegacyVTKReader(FileNames=[shared(frame)])
        yield "splishsplash", SPHNeighbors(Input=DistributePoints(Input=splash), Radius=0.1), "id"
        trixi = XMLUnstructuredGridReader(FileName=[shared("trixiparticles/fluid_1_0.vtu")])
        yield ("trixiparticles", SPHNeighbors(Input=DistributePoints(Input=trixi), Radius=0.048),
               "index")


def ints(data, name, cells=False):
    from vtkmodules.util.numpy_support import vtk_to_numpy
    attrs = data.GetCellData() if cells else data.GetPointData()
    arr = attrs.GetArray(name)
    return None if arr is None else vtk_to_numpy(arr).astype(np.int64).reshape(-1)


def answer(name, f, identity):
    """What the gathered output says: identities, counts, pair keys, figures."""
    out = t.fetch(f)
    ident = ints(out, identity)
    counts = ints(out, "NeighborCount")
    if not t.check(ident is not None and counts is not None,
                   "%s: no %s or NeighborCount in the output" % (name, identity)):
        return None
    ghost = ints(out, "vtkGhostType")
    ghost = np.zeros(len(ident), dtype=np.int64) if ghost is None else ghost
    own = (ghost & 1) == 0
    lines = out.GetLines()
    pairs = np.zeros((0, 2), dtype=np.int64)
    ghost_lines = 0
    if lines is not None and lines.GetNumberOfCells() > 0:
        from vtkmodules.util.numpy_support import vtk_to_numpy
        pairs = vtk_to_numpy(lines.GetConnectivityArray()).astype(np.int64).reshape(-1, 2)
        cg = ints(out, "vtkGhostType", cells=True)
        if cg is not None:
            flags = cg[out.GetNumberOfVerts():]
            ghost_lines = int((flags & 1).sum())
            pairs = pairs[(flags & 1) == 0]
    ends = np.sort(ident[pairs], axis=1)
    m = int(ident.max()) + 1 if len(ident) else 1
    res = dict(ids=ident[own], counts=counts[own], keys=ends[:, 0] * m + ends[:, 1], m=m,
               radius=t.field(out, "SPHNeighborsRadius"), ghost_points=int((~own).sum()),
               ghost_lines=ghost_lines)
    order = np.argsort(res["ids"], kind="stable")
    res["ids"], res["counts"] = res["ids"][order], res["counts"][order]
    if not serial:
        # The ghost copies carry their owner's count; GlobalIds unique.
        pos = np.minimum(np.searchsorted(res["ids"], ident[~own]), len(res["ids"]) - 1)
        ok = res["ids"][pos] == ident[~own]
        t.check(ok.all() and np.array_equal(res["counts"][pos], counts[~own]),
                "%s: ghost points do not carry their owner's NeighborCount" % name)
        gids = out.GetPointData().GetGlobalIds()
        if t.check(gids is not None, "%s: no GlobalIds in the output" % name):
            from vtkmodules.util.numpy_support import vtk_to_numpy
            g = vtk_to_numpy(gids).astype(np.int64)[own]
            t.check(len(np.unique(g)) == len(g), "%s: GlobalIds of the owned points repeat" % name)
            res["gid_name"] = gids.GetName()
    return res


reference = {} if serial else dict(np.load(a.reference, allow_pickle=False))
for name, f, identity in cases():
    if identity in (FAILS, FAILS_ON_RANKS):
        out = t.fetch(f)
        fails = identity == FAILS or not serial
        t.check((out.GetNumberOfPoints() == 0) == fails, "%s: %d points, expected %s"
                % (name, out.GetNumberOfPoints(), "none" if fails else "some"))
        print("%s on %d rank(s): %s" % (name, ranks, "failed everywhere, as it should"
                                        if fails else "works serially"), flush=True)
        continue
    if name.endswith("-glsl") and (reference.get(name + "/skipped") if not serial
                                   else t.fetch(f).GetNumberOfPoints() == 0):
        # No EGL here: the filter said so (an error); nothing to compare.
        reference[name + "/skipped"] = np.array(True)
        print("SKIP %s: the GLSL backend is not available" % name, flush=True)
        continue
    got = answer(name, f, identity)
    if got is None:
        continue
    if serial:
        # serially the only ghost points are a periodic box's image points
        t.check((len(got["keys"]) > 0 or name.endswith("counts")) and
                ((got["ghost_points"] > 0) if "periodic" in name else got["ghost_points"] == 0),
                "%s: serial output" % name)
        for k in ("ids", "counts", "keys", "radius"):
            reference["%s/%s" % (name, k)] = np.asarray(got[k])
        print("%s: reference of %d particles, %d pairs, radius %.9g"
              % (name, len(got["ids"]), len(got["keys"]), got["radius"]), flush=True)
        continue
    ref = {k: reference["%s/%s" % (name, k)] for k in ("ids", "counts", "keys", "radius")}
    if name in RADIUS_CLOSE:
        off = abs(got["radius"] / float(ref["radius"]) - 1.0)
        t.check(off <= RADIUS_CLOSE[name], "%s: radius %r, serial %r: %.1f %% apart"
                % (name, got["radius"], float(ref["radius"]), 100 * off))
        print("%s on %d ranks: radius %.9g, serial %.9g (%.2f %% apart)"
              % (name, ranks, got["radius"], float(ref["radius"]), 100 * off), flush=True)
        continue
    t.check(np.array_equal(got["ids"], ref["ids"]),
            "%s: %d owned points, serial %d (or identities differ, or a point is owned twice)"
            % (name, len(got["ids"]), len(ref["ids"])))
    if np.array_equal(got["ids"], ref["ids"]):
        bad = int((got["counts"] != ref["counts"]).sum())
        t.check(bad == 0, "%s: %d NeighborCounts differ from serial" % (name, bad))
    keys = np.sort(got["keys"])
    t.check(len(np.unique(keys)) == len(keys), "%s: %d pairs drawn twice"
            % (name, len(keys) - len(np.unique(keys))))
    t.check(np.array_equal(keys, np.sort(ref["keys"])), "%s: %d pairs, serial %d (or they differ)"
            % (name, len(keys), len(ref["keys"])))
    t.check(got["radius"] == float(ref["radius"]), "%s: radius %r, serial %r"
            % (name, got["radius"], float(ref["radius"])))
    if name == "pvtp":
        t.check(got.get("gid_name") == "GlobalIds", "pvtp: the input's GlobalIds are not kept (%s)"
                % got.get("gid_name"))
    print("%s on %d ranks: %d particles, %d pairs (= serial), radius %.9g; %d ghost points, "
          "%d ghost lines" % (name, ranks, len(got["ids"]), len(keys), got["radius"],
                              got["ghost_points"], got["ghost_lines"]), flush=True)
if serial:
    np.savez(a.reference, **reference)
    t.finish("sph_parallel %s serially" % a.group)
# Under MPI the verdict goes to a file: sys.exit() from pvbatch's script would
# skip MPI_Finalize and leave the other ranks in MPI_Barrier.
verdict = "%s %s on %d ranks%s" % ("fail" if t.failures() else "pass", a.group, ranks,
                                   " of a pvserver" if a.connect else "")
with open(a.verdict, "w") as v:
    v.write(verdict + "\n")
print("sph_parallel:", verdict, flush=True)
if a.connect:
    Disconnect()  # the pvserver ends with its client

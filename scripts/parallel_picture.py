"""pvbatch script: SPH Neighbors on N MPI ranks, rendered (issue 16's picture).

  xvfb-run -a -s "-screen 0 1280x1024x24" \\
    mpirun --allow-run-as-root --oversubscribe -np 2 pvbatch scripts/parallel_picture.py \\
      --plugin build/lib/paraview-5.11/plugins/SPHNeighbors/SPHNeighbors.so \\
      --input data/dam_break_10k.csv --out docs/parallel.png

(scripts/parallel-picture.sh runs exactly that.) The dam break is numbered (GenerateIds) and spread
over the ranks by Distribute Points, searched with r = 0.02 on every rank with its halo, and drawn
in two views side by side: left the particles coloured by NeighborCount (the serial counts on
every rank), right the same particles coloured by the rank that owns them (Process Id Scalars: vtkProcessId). Ghost
points and ghost lines are hidden by ParaView. Prints each rank's share.
"""
import argparse
import os

from paraview import servermanager
from paraview.simple import *  # noqa: F401,F403

ap = argparse.ArgumentParser()
ap.add_argument("--plugin", required=True)
ap.add_argument("--input", required=True)
ap.add_argument("--out", required=True)
ap.add_argument("--radius", type=float, default=0.02)
a = ap.parse_args()
LoadPlugin(a.plugin, remote=False, ns=globals())
ranks = servermanager.vtkProcessModule.GetProcessModule().GetNumberOfLocalPartitions()

table = CSVReader(FileName=[os.path.abspath(a.input)])
points = TableToPoints(Input=table, XColumn="x", YColumn="y", ZColumn="z")
spread = DistributePoints(Input=GenerateIds(Input=points))
f = SPHNeighbors(Input=spread, Radius=a.radius)
owner = ProcessIdScalars(Input=f)  # point array ProcessId: the rank holding each point
owner.UpdatePipeline()

layout = CreateLayout("parallel")
left = CreateView("RenderView")
AssignViewToLayout(view=left, layout=layout, hint=0)
layout.SplitHorizontal(0, 0.5)
right = CreateView("RenderView")
AssignViewToLayout(view=right, layout=layout, hint=2)
for v in (left, right):
    v.OrientationAxesVisibility = 0
    v.Background = [1, 1, 1]
    try:  # ParaView 5.11: the background follows the palette unless told otherwise
        v.UseColorPaletteForBackground = 0
    except AttributeError:
        pass

counts = Show(f, left)
counts.Representation = "Points"
counts.PointSize = 4
ColorBy(counts, ("POINTS", "NeighborCount"))
counts.RescaleTransferFunctionToDataRange(False, True)
counts.SetScalarBarVisibility(left, True)
bar = GetScalarBar(GetColorTransferFunction("NeighborCount"), left)
bar.Title = "NeighborCount"
bar.ComponentTitle = ""
bar.TitleColor = bar.LabelColor = [0, 0, 0]
bar.RangeLabelFormat = "%.0f"

rank = Show(owner, right)
rank.Representation = "Points"
rank.PointSize = 4
ColorBy(rank, ("POINTS", "ProcessId"))
lut = GetColorTransferFunction("ProcessId")
lut.InterpretValuesAsCategories = 1
lut.Annotations = sum((["%d" % r, "rank %d" % r] for r in range(ranks)), [])
palette = [[0.12, 0.47, 0.71], [1.0, 0.5, 0.05], [0.17, 0.63, 0.17], [0.84, 0.15, 0.16]]
lut.IndexedColors = sum((palette[r % len(palette)] for r in range(ranks)), [])
rank.SetScalarBarVisibility(right, True)
rbar = GetScalarBar(lut, right)
rbar.Title = "owner (ProcessId)"
rbar.ComponentTitle = ""
rbar.TitleColor = rbar.LabelColor = [0, 0, 0]

for b in (bar, rbar):
    b.TitleFontSize = 10
    b.LabelFontSize = 9
    b.ScalarBarLength = 0.3
    b.WindowLocation = "Any Location"
    b.Position = [0.82, 0.1]
for v, text in ((left, "NeighborCount, searched on %d ranks (r = %g)" % (ranks, a.radius)),
                (right, "owning rank (Distribute Points)")):
    title = Text(Text=text)
    shown = Show(title, v)
    shown.Color = [0, 0, 0]
    shown.FontSize = 11
    shown.WindowLocation = "Upper Center"
    v.CameraPosition = [0.6, 0.3, 0.8]
    v.CameraFocalPoint = [0.09, 0.18, 0.08]
    v.CameraViewUp = [0, 1, 0]
    v.ResetCamera()
    Render(v)

layout.SetSize(1280, 520)
os.makedirs(os.path.dirname(os.path.abspath(a.out)), exist_ok=True)
SaveScreenshot(a.out, layout, SaveAllViews=1, ImageResolution=[1280, 520])

data = servermanager.Fetch(f)
fd = data.GetFieldData()
print("parallel_picture: %s, %d ranks, %d points gathered (ghosts included), radius %g"
      % (a.out, ranks, data.GetNumberOfPoints(), fd.GetArray("SPHNeighborsRadius").GetValue(0)))

# The picture is not blank and the right view shows one colour per rank.
import numpy as np  # noqa: E402
from vtkmodules.util.numpy_support import vtk_to_numpy  # noqa: E402
from vtkmodules.vtkIOImage import vtkPNGReader  # noqa: E402
png = vtkPNGReader()
png.SetFileName(a.out)
png.Update()
rgb = vtk_to_numpy(png.GetOutput().GetPointData().GetScalars())[:, :3].astype(np.int64)
keys = (rgb[:, 0] << 16) | (rgb[:, 1] << 8) | rgb[:, 2]
drawn = float((keys != np.bincount(keys).argmax()).mean())
colours = [int(np.round(255 * c[0])) << 16 | int(np.round(255 * c[1])) << 8 | int(np.round(255 * c[2]))
           for c in palette[:ranks]]
seen = [int((np.abs(rgb - [(k >> 16) & 255, (k >> 8) & 255, k & 255]).sum(axis=1) < 40).sum())
        for k in colours]
print("parallel_picture: %.1f %% of the pixels drawn, pixels of each rank's colour %s" % (100 * drawn, seen))
ok = drawn > 0.05 and all(n > 500 for n in seen)
# Release the views before the X server goes (GLXBadContext otherwise).
Delete(counts)
Delete(rank)
Delete(left)
Delete(right)
RemoveLayout(layout)
# Under mpirun, sys.exit() from the script ends rank 0 without MPI_Finalize:
# the verdict is a line that scripts/parallel-picture.sh reads.
print("parallel_picture: %s" % ("check passed" if ok else "FAIL: picture blank or a rank's colour missing"),
      flush=True)

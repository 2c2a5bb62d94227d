"""pvbatch script of the main job: SPH Neighbors on one particle file.

  xvfb-run -a -s "-screen 0 1280x1024x24" pvbatch plugin/scripts/sph_neighbors_job.py \
      --plugin build/lib/paraview-5.11/plugins/SPHNeighbors/SPHNeighbors.so \
      --input data/dam_break_10k.csv --radius 0.02 \
      --vtp out/dam_break_neighbors.vtp --png out/dam_break_neighbors.png

Reads the particles (.csv through CSV Reader + Table To Points, anything else
through ParaView's reader for it), applies SPH Neighbors, writes the result
(.vtp: points, NeighborCount, pair lines, field data), renders the particles
coloured by NeighborCount with a colour legend (the front half clipped away
so the interior shows beside the free faces) and prints a summary.
--radius 0 lets the filter choose the radius from the data.
"""
import argparse
import os
import sys

from paraview.simple import *  # noqa: F401,F403
from paraview import servermanager

ap = argparse.ArgumentParser()
ap.add_argument("--plugin", required=True, help="path of SPHNeighbors.so")
ap.add_argument("--input", required=True, help=".csv (columns x,y,z) or any particle file")
ap.add_argument("--radius", type=float, default=0.0, help="search radius (0: from the data)")
ap.add_argument("--backend", default="Auto", choices=["Auto", "CPU", "GLSL"])
ap.add_argument("--vtp", required=True, help="output .vtp")
ap.add_argument("--png", default="", help="output .png (needs an X server: xvfb-run)")
ap.add_argument("--size", default="760x570", help="picture size WxH")
a = ap.parse_args()

LoadPlugin(a.plugin, remote=False, ns=globals())

if a.input.lower().endswith(".csv"):
    table = CSVReader(FileName=[a.input])
    source = TableToPoints(Input=table, XColumn="x", YColumn="y", ZColumn="z")
else:
    source = OpenDataFile(a.input)
    if source is None:
        sys.exit("sph_neighbors_job: no ParaView reader for %s" % a.input)

neighbors = SPHNeighbors(Input=source, Radius=a.radius, Backend=a.backend, GenerateLines=1)
neighbors.UpdatePipeline()
result = servermanager.Fetch(neighbors)
counts_array = result.GetPointData().GetArray("NeighborCount")
if counts_array is None:
    sys.exit("sph_neighbors_job: SPH Neighbors failed (see the error above)")


def field(name):
    arr = result.GetFieldData().GetAbstractArray(name)
    value = arr.GetVariantValue(0)
    return value.ToString() if arr.IsA("vtkStringArray") else value.ToDouble()


n = result.GetNumberOfPoints()
lo, hi = counts_array.GetRange(0)
total = sum(int(counts_array.GetTuple1(i)) for i in range(n))
pairs = int(field("SPHNeighborsPairCount"))
radius = field("SPHNeighborsRadius")
backend = field("SPHNeighborsBackend")
search_s = field("SPHNeighborsSearchSeconds")
filter_s = field("SPHNeighborsFilterSeconds")

os.makedirs(os.path.dirname(os.path.abspath(a.vtp)), exist_ok=True)
SaveData(a.vtp, proxy=neighbors, DataMode="Binary", CompressorType="ZLib")

if a.png:
    width, height = (int(v) for v in a.size.lower().split("x"))
    bounds = result.GetBounds()
    centre = [(bounds[0] + bounds[1]) / 2, (bounds[2] + bounds[3]) / 2, (bounds[4] + bounds[5]) / 2]
    # Keep the back half (z below the middle): the cut shows the interior.
    clip = Clip(Input=neighbors, ClipType="Plane", Crinkleclip=1)
    clip.ClipType.Origin = centre
    clip.ClipType.Normal = [0.0, 0.0, 1.0]
    clip.Invert = 1
    view = CreateView("RenderView")
    view.ViewSize = [width, height]
    view.OrientationAxesVisibility = 0
    try:
        view.UseColorPaletteForBackground = 0
    except AttributeError:
        pass
    view.Background = [1.0, 1.0, 1.0]
    rep = Show(clip, view)
    rep.Representation = "Points"
    ColorBy(rep, ("POINTS", "NeighborCount"))
    rep.PointSize = 4.0
    rep.RenderPointsAsSpheres = 1
    lut = GetColorTransferFunction("NeighborCount")
    lut.ApplyPreset("Turbo", True)
    lut.RescaleTransferFunction(lo, hi)
    lut.AutomaticRescaleRangeMode = "Never"
    bar = GetScalarBar(lut, view)
    bar.Title = "NeighborCount"
    bar.ComponentTitle = ""
    bar.TitleColor = [0.1, 0.1, 0.1]
    bar.LabelColor = [0.1, 0.1, 0.1]
    bar.TitleFontSize = 16
    bar.LabelFontSize = 14
    bar.ScalarBarLength = 0.6
    bar.AutomaticLabelFormat = 0
    bar.LabelFormat = "%.0f"
    bar.RangeLabelFormat = "%.0f"
    bar.WindowLocation = "Any Location"
    bar.Position = [0.86, 0.2]
    bar.Visibility = 1
    text = Text(Text="SPH Neighbors  %s\nN = %d, r = %.4g, %d pairs, neighbours %d-%d (mean %.1f)\n"
                     "back half shown: the cut exposes the interior"
                % (os.path.basename(a.input), n, radius, pairs, lo, hi, total / max(n, 1)))
    trep = Show(text, view)
    trep.Color = [0.1, 0.1, 0.1]
    trep.FontSize = 13
    trep.WindowLocation = "Upper Left Corner"
    trep.Justification = "Left"
    Render(view)  # the first render resets the camera: set it afterwards
    view.CameraFocalPoint = centre
    view.CameraPosition = [centre[0] + 0.9, centre[1] + 0.45, centre[2] + 1.1]
    view.CameraViewUp = [0.0, 1.0, 0.0]
    view.ResetCamera()
    view.CameraParallelProjection = 0
    view.GetActiveCamera().Dolly(0.8)  # step back: room for the caption
    Render(view)
    SaveScreenshot(a.png, view, ImageResolution=[width, height])
    Delete(trep)
    Delete(rep)
    Delete(view)  # before the X server goes (xvfb-run)

print("SPH Neighbors summary")
print("  input     %s" % a.input)
print("  N         %d particles" % n)
print("  radius    %.9g (%s)" % (radius, field("SPHNeighborsRadiusSource")))
print("  pairs     %d unordered (%d directed)" % (pairs, total))
print("  count     min %d / mean %.3f / max %d" % (lo, total / max(n, 1), hi))
print("  backend   %s (%s)" % (backend, field("SPHNeighborsBackendReason")))
print("  time      search %.4f s (library), filter %.4f s (whole RequestData)" % (search_s, filter_s))
print("  wrote     %s%s" % (a.vtp, (", " + a.png) if a.png else ""))

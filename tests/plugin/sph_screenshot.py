"""pvbatch test (under xvfb-run): particles coloured by NeighborCount to PNG.

Checks that Show() gives the Points representation coloured by NeighborCount
without being told (the plugin's hints and active scalars), then that the
PNG is not blank and has more than one colour.
"""
import argparse
import os
import sys

sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))
import numpy as np  # noqa: E402
from paraview.simple import *  # noqa: E402,F401,F403
import sphnb_pvtest as t  # noqa: E402
from vtkmodules.util.numpy_support import vtk_to_numpy  # noqa: E402
from vtkmodules.vtkIOImage import vtkPNGReader  # noqa: E402

ap = argparse.ArgumentParser()
ap.add_argument("--plugin", required=True)
ap.add_argument("--project-data", required=True)
ap.add_argument("--out", required=True)
a = ap.parse_args()
t.load_plugin(a.plugin, globals())

table = CSVReader(FileName=[os.path.join(a.project_data, "dam_break_10k.csv")])
src = TableToPoints(Input=table, XColumn="x", YColumn="y", ZColumn="z")
f = SPHNeighbors(Input=src, Radius=0.02)
view = CreateView("RenderView")
view.ViewSize = [640, 480]
view.OrientationAxesVisibility = 0
view.Background = [1, 1, 1]
try:  # ParaView 5.11: the background follows the palette unless told otherwise
    view.UseColorPaletteForBackground = 0
except AttributeError:
    pass
rep = Show(f, view)
t.check(rep.Representation == "Points", "representation %r, expected Points" % rep.Representation)
t.check(list(rep.ColorArrayName) == ["POINTS", "NeighborCount"],
        "not coloured by NeighborCount on Show: %r" % (list(rep.ColorArrayName),))
rep.PointSize = 4
rep.RescaleTransferFunctionToDataRange(False, True)
rep.SetScalarBarVisibility(view, True)
view.CameraPosition = [0.6, 0.3, 0.8]
view.CameraFocalPoint = [0.09, 0.18, 0.08]
view.CameraViewUp = [0, 1, 0]
view.ResetCamera()
Render(view)
if os.path.exists(a.out):
    os.remove(a.out)
SaveScreenshot(a.out, view, ImageResolution=[640, 480])
t.check(os.path.exists(a.out) and os.path.getsize(a.out) > 0, "no PNG written to %s" % a.out)

r = vtkPNGReader()
r.SetFileName(a.out)
r.Update()
img = r.GetOutput()
dims = img.GetDimensions()
px = vtk_to_numpy(img.GetPointData().GetScalars())
t.check(dims[0] == 640 and dims[1] == 480, "image size %r" % (dims,))
rgb = px[:, :3].astype(np.int64)
keys = (rgb[:, 0] << 16) | (rgb[:, 1] << 8) | rgb[:, 2]
background = np.bincount(keys).argmax() if len(keys) else 0
colours, freq = np.unique(keys, return_counts=True)
foreground = float((keys != background).mean())
t.check(foreground > 0.02, "image nearly blank: %.4f of the pixels differ from the background" % foreground)
# Several distinct colours, each on a fair number of pixels (not antialiasing only).
t.check((freq > 50).sum() > 5, "only %d colours on more than 50 pixels" % (freq > 50).sum())
print("sph_screenshot: %s %dx%d, %.1f%% non-background, %d colours (%d on > 50 pixels)"
      % (a.out, dims[0], dims[1], 100 * foreground, len(colours), (freq > 50).sum()))
# Release the view before the X server goes: exiting with a live render
# window gives GLXBadContext from Xvfb.
Delete(rep)
Delete(view)
del rep, view
t.finish("sph_screenshot")

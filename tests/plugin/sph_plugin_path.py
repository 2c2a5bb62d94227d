"""pvbatch test: the plugin auto-loads through PV_PLUGIN_PATH (no LoadPlugin)."""
import sys
from paraview.simple import *  # noqa: F401,F403
import paraview.simple as simple

if not hasattr(simple, "SPHNeighbors"):
    print("FAIL: SPHNeighbors not defined; PV_PLUGIN_PATH did not load the plugin")
    sys.exit(1)
src = simple.PointSource(NumberOfPoints=500, Radius=1.0)
f = simple.SPHNeighbors(Input=src, Radius=0.3)
f.UpdatePipeline()
from paraview import servermanager  # noqa: E402
out = servermanager.Fetch(f)
counts = out.GetPointData().GetArray("NeighborCount")
if counts is None or out.GetNumberOfLines() * 2 != sum(counts.GetValue(i) for i in range(500)):
    print("FAIL: bad output through PV_PLUGIN_PATH")
    sys.exit(1)
print("sph_plugin_path: SPHNeighbors auto-loaded, %d lines" % out.GetNumberOfLines())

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
# The proxy's documentation and GUI hints (SPH menu, Points representation).
doc = f.SMProxy.GetDocumentation()
hints = f.SMProxy.GetHints()
menu = hints.FindNestedElementByName("ShowInMenu") if hints else None
rep = hints.FindNestedElementByName("RepresentationType") if hints else None
problems = []
if not doc.GetShortHelp() or not doc.GetLongHelp() or "NeighborCount" not in (doc.GetDescription() or ""):
    problems.append("documentation strings missing")
if menu is None or menu.GetAttribute("category") != "SPH":
    problems.append("not in the SPH menu category")
if rep is None or rep.GetAttribute("type") != "Points":
    problems.append("no Points representation hint")
if f.SMProxy.GetXMLLabel() != "SPH Neighbors":
    problems.append("label %r" % f.SMProxy.GetXMLLabel())
for name in ("SupportFactor", "SmoothingLengthArray", "NumberOfThreads"):
    if f.SMProxy.GetProperty(name).GetPanelVisibility() != "advanced":
        problems.append("%s is not an advanced property" % name)
if list(f.GetProperty("Backend").Available) != ["Auto", "CPU", "GLSL"]:
    problems.append("Backend choices %r" % list(f.GetProperty("Backend").Available))
if problems:
    print("FAIL: " + "; ".join(problems))
    sys.exit(1)
print("sph_plugin_path: SPHNeighbors auto-loaded, %d lines; menu SPH, Points hint, docs: %s"
      % (out.GetNumberOfLines(), doc.GetShortHelp()))

#!/usr/bin/env python3
"""The ParaView GUI with per-particle smoothing lengths (issue 14).

Run by the system Python: starts Xvfb and `paraview --script=...` with a
private settings folder (no welcome dialog). The script, run by the GUI's own
Python, loads the plugin, gives the bundled dam break a varying h
(Calculator), applies SPH Neighbors with NeighborDefinition Symmetric, shows
it and saves a screenshot of the GUI's render view; it writes what it saw to a
JSON file: the new properties and their panel visibility (what the Properties
panel shows), the colouring array, the NeighborCount range under Symmetric
and under Fixed radius, the NeighborDirection array, and the screenshot's
colours. This driver then closes the window as a user would
(WM_DELETE_WINDOW) and checks it all. Exit codes: 0 pass, 1 fail, 77 skip.

    gui_smoothing.py --plugin SPHNeighbors.so --csv data/dam_break_10k.csv --work DIR
"""
import argparse
import json
import os
import sys
import time

sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))
import exit_paths as x  # noqa: E402  (Xvfb, windows, hard-kill helpers)

SCRIPT = r'''
from paraview.simple import *
import json
LoadPlugin(PLUGIN, remote=False, ns=globals())
table = CSVReader(FileName=[CSV])
pts = TableToPoints(Input=table, XColumn="x", YColumn="y", ZColumn="z")
calc = Calculator(Input=pts, ResultArrayName="h", Function="0.006+0.05*coordsX")
f = SPHNeighbors(Input=calc, NeighborDefinition="Symmetric", SupportFactor=1.5)
seen = {"properties": [p for p in f.ListProperties()]}
for name in ("NeighborDefinition", "StrictInequality", "SupportFactor"):
    prop = f.GetProperty(name)
    seen[name + "_visibility"] = prop.GetPanelVisibility() if prop else None
seen["definitions"] = list(f.GetProperty("NeighborDefinition").Available)
view = GetActiveViewOrCreate("RenderView")
rep = Show(f, view)
seen["color_array"] = list(rep.ColorArrayName)
view.ResetCamera()
Render(view)
SaveScreenshot(PNG, view, ImageResolution=[640, 480])
out = servermanager.Fetch(f)
counts = out.GetPointData().GetArray("NeighborCount")
seen["symmetric_range"] = list(counts.GetRange())
seen["direction"] = out.GetCellData().GetArray("NeighborDirection") is not None
f.NeighborDefinition = "Fixed radius"
f.Radius = 0.02
seen["fixed_range"] = list(servermanager.Fetch(f).GetPointData().GetArray("NeighborCount").GetRange())
f.NeighborDefinition = "Symmetric"
Render(view)
from vtkmodules.vtkIOImage import vtkPNGReader
from vtkmodules.util.numpy_support import vtk_to_numpy
r = vtkPNGReader()
r.SetFileName(PNG)
r.Update()
img = vtk_to_numpy(r.GetOutput().GetPointData().GetScalars())[:, :3]
seen["colours"] = int(len({tuple(c) for c in img[::7].tolist()}))
json.dump(seen, open(RESULT, "w"))
'''


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--plugin", required=True)
    ap.add_argument("--csv", required=True)
    ap.add_argument("--work", required=True)
    ap.add_argument("--paraview", default="paraview")
    ap.add_argument("--timeout", type=float, default=90)
    a = ap.parse_args()
    try:
        from Xlib import display as xdisplay
    except ImportError:
        print("SKIP: python3-xlib is not installed")
        return x.SKIP
    os.makedirs(a.work, exist_ok=True)
    result = os.path.join(a.work, "gui_smoothing.json")
    png = os.path.join(a.work, "gui_smoothing.png")
    for path in (result, png):
        if os.path.exists(path):
            os.remove(path)
    script = os.path.join(a.work, "gui_smoothing_script.py")
    open(script, "w").write("PLUGIN = %r\nCSV = %r\nPNG = %r\nRESULT = %r\n" % (
        a.plugin, a.csv, png, result) + SCRIPT)
    home = os.path.join(a.work, "home")
    config = os.path.join(home, ".config", "ParaView")
    os.makedirs(config, exist_ok=True)
    open(os.path.join(config, "ParaView5.11.0.ini"), "w").write(
        "[General]\nGeneralSettings.ShowWelcomeDialog=false\n")
    xvfb, name = x.start_xvfb()
    problems = []
    try:
        env = dict(os.environ, DISPLAY=name, PYTHONDONTWRITEBYTECODE="1", HOME=home,
                   XDG_CONFIG_HOME=os.path.join(home, ".config"))
        gui = x.start([a.paraview, "--script=" + script], env=env)
        deadline = time.time() + a.timeout
        while not os.path.exists(result) and time.time() < deadline and gui.poll() is None:
            time.sleep(0.3)
        time.sleep(1.0)
        d = xdisplay.Display(name)
        for attempt in range(6):
            window = x.paraview_window(d)
            if window is None or gui.poll() is not None:
                break
            x.ask_to_close(d, window)
            waited = time.time() + 5.0
            while time.time() < waited and gui.poll() is None:
                time.sleep(0.2)
        d.close()
        rc, out = x.finish(gui, a.timeout, "paraview")
        if rc != 0:
            problems.append("paraview ended with %s" % rc)
    finally:
        xvfb.kill()
        xvfb.wait()
    if not os.path.exists(result):
        problems.append("the GUI script did not finish (see its output above)")
        print(out[-4000:] if "out" in dir() else "")
    else:
        seen = json.load(open(result))
        print(json.dumps(seen))
        for p in ("NeighborDefinition", "StrictInequality"):
            if p not in seen["properties"]:
                problems.append("property %s missing" % p)
        if seen.get("NeighborDefinition_visibility") != "default":
            problems.append("NeighborDefinition not shown by default: %r"
                            % seen.get("NeighborDefinition_visibility"))
        if seen.get("definitions") != ["Fixed radius", "Gather", "Scatter", "Symmetric", "Mean"]:
            problems.append("NeighborDefinition values %r" % seen.get("definitions"))
        if seen.get("color_array") != ["POINTS", "NeighborCount"]:
            problems.append("coloured by %r" % seen.get("color_array"))
        if not seen.get("direction"):
            problems.append("no NeighborDirection cell array")
        if seen.get("symmetric_range") == seen.get("fixed_range"):
            problems.append("Symmetric counts look like the fixed radius's")
        if seen.get("colours", 0) < 3:
            problems.append("screenshot has %s colours" % seen.get("colours"))
    for p in problems:
        print("FAIL:", p)
    print("gui_smoothing: %s" % ("FAILED" if problems else "passed"))
    return 1 if problems else 0


if __name__ == "__main__":
    sys.exit(main())

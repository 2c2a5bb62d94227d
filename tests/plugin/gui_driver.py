"""Runs a script inside the ParaView GUI and returns what it saw.

Used by the gui_*.py tests: starts Xvfb and `paraview --script=...` with a
private settings folder (no welcome dialog); the script, run by the GUI's
own Python, gets the names given in `names` as globals and writes what it saw
to RESULT (a JSON file) and a screenshot to PNG. The GUI is then closed as a
user would (WM_DELETE_WINDOW); a GUI that does not end is killed.
"""
import argparse
import json
import os
import time

import exit_paths as x  # Xvfb, windows, hard-kill helpers

# Given to every script before its own text: paraview.simple and the plugin
# loaded, json, a CSV file as points, the colours of a screenshot.
PRELUDE = r'''
from paraview.simple import *
import json
LoadPlugin(PLUGIN, remote=False, ns=globals())


def csv_points(path):
    return TableToPoints(Input=CSVReader(FileName=[path]), XColumn="x", YColumn="y", ZColumn="z")


def show(f, names):
    """Shows filter f in the render view and saves the screenshot; returns
    (seen, view), seen holding the filter's properties, the panel visibility
    of `names` and the colouring array."""
    seen = {"properties": [p for p in f.ListProperties()]}
    for name in names:
        prop = f.GetProperty(name)
        seen[name + "_visibility"] = prop.GetPanelVisibility() if prop else None
    view = GetActiveViewOrCreate("RenderView")
    rep = Show(f, view)
    seen["color_array"] = list(rep.ColorArrayName)
    view.ResetCamera()
    Render(view)
    SaveScreenshot(PNG, view, ImageResolution=[640, 480])
    return seen, view


def finish(seen, view):
    """Renders once more, then the screenshot's colours and `seen` to RESULT."""
    Render(view)
    seen["colours"] = png_colours(PNG)
    json.dump(seen, open(RESULT, "w"))


def png_colours(path):
    from vtkmodules.vtkIOImage import vtkPNGReader
    from vtkmodules.util.numpy_support import vtk_to_numpy
    r = vtkPNGReader()
    r.SetFileName(path)
    r.Update()
    img = vtk_to_numpy(r.GetOutput().GetPointData().GetScalars())[:, :3]
    return int(len({tuple(c) for c in img[::7].tolist()}))
'''


def arguments(*extra):
    """The options every GUI test takes, and `extra` (required) ones."""
    ap = argparse.ArgumentParser()
    ap.add_argument("--plugin", required=True)
    for name in extra:
        ap.add_argument(name, required=True)
    ap.add_argument("--work", required=True)
    ap.add_argument("--paraview", default="paraview")
    ap.add_argument("--timeout", type=float, default=90)
    return ap.parse_args()


def check_shown(seen, problems, properties):
    """What every GUI test checks: `properties` listed, the first shown by
    default, the particles coloured by NeighborCount, a screenshot of several
    colours (the script records `properties`, `<name>_visibility`,
    `color_array` and, through finish(), `colours`)."""
    for p in properties:
        if p not in seen["properties"]:
            problems.append("property %s missing" % p)
    first = properties[0]
    if seen.get(first + "_visibility") != "default":
        problems.append("%s not shown by default: %r" % (first, seen.get(first + "_visibility")))
    if seen.get("color_array") != ["POINTS", "NeighborCount"]:
        problems.append("coloured by %r" % seen.get("color_array"))
    if seen.get("colours", 0) < 3:
        problems.append("screenshot has %s colours" % seen.get("colours"))


def main(name, script, names, a, check):
    """Runs `script` in the GUI (run()), then check(seen, problems) on what it
    saw; prints the problems and the verdict and returns the exit code (77
    without python3-xlib)."""
    try:
        seen, problems = run(name, script, dict(names, PLUGIN=a.plugin), a.work, a.paraview,
                             a.timeout)
    except ImportError:
        print("SKIP: python3-xlib is not installed")
        return x.SKIP
    if seen is not None:
        check(seen, problems)
    for p in problems:
        print("FAIL:", p)
    print("%s: %s" % (name, "FAILED" if problems else "passed"))
    return 1 if problems else 0


def run(name, script, names, work, paraview, timeout):
    """Returns (seen, problems): seen the script's JSON (None when it did not
    finish), problems a list of what went wrong around it. Raises ImportError
    without python3-xlib (the caller skips)."""
    from Xlib import display as xdisplay
    os.makedirs(work, exist_ok=True)
    result = os.path.join(work, name + ".json")
    png = os.path.join(work, name + ".png")
    for path in (result, png):
        if os.path.exists(path):
            os.remove(path)
    path = os.path.join(work, name + "_script.py")
    header = "".join("%s = %r\n" % kv for kv in dict(names, PNG=png, RESULT=result).items())
    open(path, "w").write(header + PRELUDE + script)
    home = os.path.join(work, "home")
    config = os.path.join(home, ".config", "ParaView")
    os.makedirs(config, exist_ok=True)
    open(os.path.join(config, "ParaView5.11.0.ini"), "w").write(
        "[General]\nGeneralSettings.ShowWelcomeDialog=false\n")
    xvfb, display = x.start_xvfb()
    problems, out = [], ""
    try:
        env = dict(os.environ, DISPLAY=display, PYTHONDONTWRITEBYTECODE="1", HOME=home,
                   XDG_CONFIG_HOME=os.path.join(home, ".config"))
        gui = x.start([paraview, "--script=" + path], env=env)
        deadline = time.time() + timeout
        while not os.path.exists(result) and time.time() < deadline and gui.poll() is None:
            time.sleep(0.3)
        time.sleep(1.0)
        d = xdisplay.Display(display)
        for attempt in range(6):
            window = x.paraview_window(d)
            if window is None or gui.poll() is not None:
                break
            x.ask_to_close(d, window)
            waited = time.time() + 5.0
            while time.time() < waited and gui.poll() is None:
                time.sleep(0.2)
        d.close()
        rc, out = x.finish(gui, timeout, "paraview")
        if rc != 0:
            problems.append("paraview ended with %s" % rc)
    finally:
        x.stop_xvfb(xvfb)
    if not os.path.exists(result):
        problems.append("the GUI script did not finish (see its output above)")
        print(out[-4000:])
        return None, problems
    seen = json.load(open(result))
    print(json.dumps(seen))
    return seen, problems

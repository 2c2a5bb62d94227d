#!/usr/bin/env python3
"""The ParaView GUI with a periodic box (issue 15).

Run by the system Python through gui_driver.py (Xvfb, `paraview --script`,
the window closed as a user would). The frame is data/generate.py's periodic
kind: a whole 20^3 lattice of spacing 0.01 filling the box [0, 0.2)^3, written
as CSV here. The script, run by the GUI's own Python, loads the plugin,
applies SPH Neighbors with r = 0.021 (no pair exactly at r) fully periodic in
that box, shows it and saves a screenshot; it writes what it saw to a JSON
file: the new properties and their panel visibility, the colouring array,
NeighborCount's range periodic (every particle 32: the same neighbours across
the faces) and open (fewer at the faces), the image points (DUPLICATEPOINT,
ImageOf) and the longest line, and the screenshot's colours; this driver
checks it all. Exit codes: 0 pass, 1 fail, 77 skip.

    gui_periodic.py --plugin SPHNeighbors.so --generate data/generate.py --work DIR
"""
import os
import subprocess
import sys

sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))
import gui_driver  # noqa: E402  (Xvfb, the GUI, its script's JSON)

SCRIPT = r'''
import math
pts = csv_points(CSV)
f = SPHNeighbors(Input=pts, Radius=0.021, PeriodicAxes=[1, 1, 1],
                 PeriodicBox=[0, 0.2, 0, 0.2, 0, 0.2])
seen, view = show(f, ("PeriodicAxes", "PeriodicBox"))
out = servermanager.Fetch(f)
pd = out.GetPointData()
n = out.GetNumberOfPoints()
ghost = pd.GetArray("vtkGhostType")
own = [i for i in range(n) if not ghost or int(ghost.GetValue(i)) == 0]
counts = pd.GetArray("NeighborCount")
seen["periodic_range"] = [min(counts.GetValue(i) for i in own), max(counts.GetValue(i) for i in own)]
seen["own_points"] = len(own)
seen["image_points"] = n - len(own)
seen["image_of"] = pd.GetArray("ImageOf") is not None
longest = 0.0
lines = out.GetLines()
conn = lines.GetConnectivityArray()
for k in range(lines.GetNumberOfCells()):
    a, b = out.GetPoint(int(conn.GetValue(2 * k))), out.GetPoint(int(conn.GetValue(2 * k + 1)))
    longest = max(longest, math.dist(a, b))
seen["longest_line"] = longest
f.PeriodicAxes = [0, 0, 0]
open_counts = servermanager.Fetch(f).GetPointData().GetArray("NeighborCount")
seen["open_range"] = list(open_counts.GetRange())
f.PeriodicAxes = [1, 1, 1]
finish(seen, view)
'''


def check(seen, problems):
    gui_driver.check_shown(seen, problems, ("PeriodicAxes", "PeriodicBox"))
    if seen.get("PeriodicBox_visibility") != "default":
        problems.append("PeriodicBox not shown by default: %r" % seen.get("PeriodicBox_visibility"))
    if seen.get("periodic_range") != [32, 32]:
        problems.append("periodic NeighborCount range %r, expected 32 everywhere"
                        % seen.get("periodic_range"))
    if seen.get("own_points") != 8000:
        problems.append("%r own points, expected the 8000 particles" % seen.get("own_points"))
    if not seen.get("image_points", 0) > 0 or not seen.get("image_of"):
        problems.append("no image points (ImageOf) for the pairs across the faces")
    if not seen.get("longest_line", 1.0) <= 0.021:
        problems.append("a line of length %r crosses the box" % seen.get("longest_line"))
    if not (seen.get("open_range", [32])[0] < 32):
        problems.append("open box counts %r: the faces should have fewer"
                        % seen.get("open_range"))


def main():
    a = gui_driver.arguments("--generate")
    os.makedirs(a.work, exist_ok=True)
    csv = os.path.join(a.work, "periodic_8000.csv")
    subprocess.run([sys.executable, a.generate, "periodic", "8000", csv], check=True)
    return gui_driver.main("gui_periodic", SCRIPT, {"CSV": csv}, a, check)


if __name__ == "__main__":
    sys.exit(main())

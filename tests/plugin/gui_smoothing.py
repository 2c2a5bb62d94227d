#!/usr/bin/env python3
"""The ParaView GUI with per-particle smoothing lengths (issue 14).

Run by the system Python through gui_driver.py (Xvfb, `paraview --script`,
the window closed as a user would). The script, run by the GUI's own Python,
loads the plugin, gives the bundled dam break a varying h
(Calculator), applies SPH Neighbors with NeighborDefinition Symmetric, shows
it and saves a screenshot of the GUI's render view; it writes what it saw to a
JSON file: the new properties and their panel visibility (what the Properties
panel shows), the colouring array, the NeighborCount range under Symmetric
and under Fixed radius, the NeighborDirection array, and the screenshot's
colours; this driver checks it all. Exit codes: 0 pass, 1 fail, 77 skip.

    gui_smoothing.py --plugin SPHNeighbors.so --csv data/dam_break_10k.csv --work DIR
"""
import os
import sys

sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))
import gui_driver  # noqa: E402  (Xvfb, the GUI, its script's JSON)

SCRIPT = r'''
pts = csv_points(CSV)
calc = Calculator(Input=pts, ResultArrayName="h", Function="0.006+0.05*coordsX")
f = SPHNeighbors(Input=calc, NeighborDefinition="Symmetric", SupportFactor=1.5)
seen, view = show(f, ("NeighborDefinition", "StrictInequality", "SupportFactor"))
seen["definitions"] = list(f.GetProperty("NeighborDefinition").Available)
out = servermanager.Fetch(f)
counts = out.GetPointData().GetArray("NeighborCount")
seen["symmetric_range"] = list(counts.GetRange())
seen["direction"] = out.GetCellData().GetArray("NeighborDirection") is not None
f.NeighborDefinition = "Fixed radius"
f.Radius = 0.02
seen["fixed_range"] = list(servermanager.Fetch(f).GetPointData().GetArray("NeighborCount").GetRange())
f.NeighborDefinition = "Symmetric"
finish(seen, view)
'''


def check(seen, problems):
    gui_driver.check_shown(seen, problems, ("NeighborDefinition", "StrictInequality"))
    if seen.get("definitions") != ["Fixed radius", "Gather", "Scatter", "Symmetric", "Mean"]:
        problems.append("NeighborDefinition values %r" % seen.get("definitions"))
    if not seen.get("direction"):
        problems.append("no NeighborDirection cell array")
    if seen.get("symmetric_range") == seen.get("fixed_range"):
        problems.append("Symmetric counts look like the fixed radius's")


def main():
    a = gui_driver.arguments("--csv")
    return gui_driver.main("gui_smoothing", SCRIPT, {"CSV": a.csv}, a, check)


if __name__ == "__main__":
    sys.exit(main())

"""pvbatch benchmark: the SPH Neighbors filter's own cost beside the search.

  pvbatch bench/plugin_overhead.py --plugin build/lib/paraview-5.11/plugins/SPHNeighbors/SPHNeighbors.so \
      [--n 1000000] [--radius 0.02] [--repeat 5] [--work /tmp]

Generates a damBreak frame with data/generate.py (raw .f64), writes it as
.vtp with VTK (float64 and float32 points), reads it with ParaView's XML
PolyData reader and runs SPH Neighbors repeatedly in several variants. For
each run the filter reports, in its output field data, the library's own
search time (SPHNeighborsSearchSeconds) and the whole RequestData time
(SPHNeighborsFilterSeconds); their difference is the filter's own cost:
gathering the points (in place for float/double), NeighborCount, vertex and
line cells. "update" is the wall time of UpdatePipeline() around it
(ParaView's executive and data-information gathering included).
Prints a Markdown table (median and min over the repeats).
"""
import argparse
import os
import statistics
import subprocess
import sys
import time

import numpy as np
from paraview.simple import *  # noqa: F401,F403
from vtkmodules.util.numpy_support import numpy_to_vtk
from vtkmodules.vtkCommonCore import vtkPoints
from vtkmodules.vtkCommonDataModel import vtkPolyData
from vtkmodules.vtkIOXML import vtkXMLPolyDataWriter

ap = argparse.ArgumentParser()
ap.add_argument("--plugin", required=True)
ap.add_argument("--n", type=int, default=1000000)
ap.add_argument("--radius", type=float, default=0.02)
ap.add_argument("--repeat", type=int, default=5)
ap.add_argument("--work", default="/tmp")
a = ap.parse_args()
LoadPlugin(a.plugin, remote=False, ns=globals())

here = os.path.dirname(os.path.abspath(__file__))
raw = os.path.join(a.work, "sphnb_bench_damBreak_%d.f64" % a.n)
if not os.path.exists(raw):
    subprocess.check_call(["/usr/bin/python3", os.path.join(here, "..", "data", "generate.py"),
                           "damBreak", str(a.n), raw])
p64 = np.fromfile(raw, dtype="<f8").reshape(-1, 3)
files = {}
for name, p in (("float64", p64), ("float32", p64.astype(np.float32))):
    path = os.path.join(a.work, "sphnb_bench_damBreak_%d_%s.vtp" % (a.n, name))
    if not os.path.exists(path):
        pd = vtkPolyData()
        pts = vtkPoints()
        pts.SetData(numpy_to_vtk(np.ascontiguousarray(p), deep=True))
        pd.SetPoints(pts)
        w = vtkXMLPolyDataWriter()
        w.SetFileName(path)
        w.SetInputData(pd)
        w.SetDataModeToAppended()
        w.EncodeAppendedDataOff()
        w.SetCompressorTypeToNone()
        if w.Write() != 1:
            sys.exit("cannot write " + path)
    files[name] = path

readers = {k: XMLPolyDataReader(FileName=[v]) for k, v in files.items()}
for r in readers.values():
    r.UpdatePipeline()

variants = [
    ("float64, lines + vertices (default)", "float64", dict(Radius=a.radius)),
    ("float32, lines + vertices", "float32", dict(Radius=a.radius)),
    ("float64, lines, no vertices", "float64", dict(Radius=a.radius, GenerateVertices=0)),
    ("float64, counts only (GenerateLines 0)", "float64", dict(Radius=a.radius, GenerateLines=0)),
    ("float64, counts only, Radius 0 (spacing estimate)", "float64",
     dict(Radius=0.0, GenerateLines=0)),
]


def value(proxy, name):
    return proxy.FieldData[name].GetRange(0)[0]


rows = []
for label, kind, props in variants:
    f = SPHNeighbors(Input=readers[kind], **props)
    search, filt, update = [], [], []
    for k in range(a.repeat + 1):
        # Toggle a property the result does not depend on: forces a re-run.
        f.SpacingSampleSize = 2000 + (k % 2)
        t0 = time.perf_counter()
        f.UpdatePipeline()
        t1 = time.perf_counter()
        if k == 0:
            continue  # warm-up (first allocation of the output arrays)
        search.append(value(f, "SPHNeighborsSearchSeconds"))
        filt.append(value(f, "SPHNeighborsFilterSeconds"))
        update.append(t1 - t0)
    info = f.GetDataInformation()
    pairs = int(value(f, "SPHNeighborsPairCount"))
    radius = value(f, "SPHNeighborsRadius")
    own = [b - s for s, b in zip(search, filt)]
    ph = f.FieldData["SPHNeighborsFilterPhaseSeconds"]
    phases = [ph.GetRange(c)[0] for c in range(7)]  # of the last run
    rows.append((label, info.GetNumberOfPoints(), radius, pairs, search, filt, own, update, phases))
    print("%-52s N %d r %.5g pairs %d  search %.4f  filter %.4f  own %.4f  update %.4f"
          % (label, info.GetNumberOfPoints(), radius, pairs, statistics.median(search),
             statistics.median(filt), statistics.median(own), statistics.median(update)), flush=True)
    Delete(f)


def ms(v):
    return "%.1f / %.1f" % (1000 * statistics.median(v), 1000 * min(v))


print()
print("SMP backend: %s; repeats: %d (after one warm-up run); times in ms, median / min"
      % (os.environ.get("VTK_SMP_BACKEND_IN_USE", "default (Sequential in Debian's VTK)"), a.repeat))
print()
print("| variant | N | radius | pairs | search (library) | filter (RequestData) | filter's own | own / search | UpdatePipeline |")
print("|---|---|---|---|---|---|---|---|---|")
for label, n, radius, pairs, search, filt, own, update, phases in rows:
    print("| %s | %d | %.5g | %d | %s | %s | %s | %.0f %% | %s |"
          % (label, n, radius, pairs, ms(search), ms(filt), ms(own),
             100 * statistics.median(own) / statistics.median(search), ms(update)))

print()
print("Filter phases of the last run of each variant, ms (search call = sphnb_search wall time):")
print()
names = ["gather", "radius", "search call", "NeighborCount", "vertices", "lines", "release"]
print("| variant | " + " | ".join(names) + " |")
print("|---|" + "---|" * len(names))
for row in rows:
    print("| %s | " % row[0] + " | ".join("%.1f" % (1000 * v) for v in row[8]) + " |")

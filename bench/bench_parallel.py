#!/usr/bin/env python3
"""Strong scaling of the SPH Neighbors plugin under MPI (issue 16, item 2).

  python3 bench/bench_parallel.py --plugin build/lib/paraview-5.11/plugins/SPHNeighbors/SPHNeighbors.so \\
      [--sizes 1000000,4000000] [--ranks 1,2,4] [--repeat 3] [--radius 0.02] [--work /tmp/sphnb_parallel]

For each size N it generates a damBreak frame (data/generate.py, spacing 0.01), writes it once as
an appended raw .vtp (the format ParaView reads fastest here), then for each rank count P runs

  mpirun --allow-run-as-root --oversubscribe -np P pvbatch --symmetric bench_parallel.py --worker ...

with NumberOfThreads = cores / P (at least 1; --threads overrides), in which every rank reads the .vtp (a single-piece file lands on rank 0), numbers the points
(GenerateIds) and spreads them spatially (DistributePoints), as tests/plugin/sph_parallel.py does,
then runs SPH Neighbors --repeat times (Radius fixed, lines and vertices on, Backend Auto). Each
rank writes its figures from its own output's field data: SPHNeighborsFilterSeconds (the whole
RequestData), SPHNeighborsSearchSeconds (the library), SPHNeighborsHaloSeconds (the exchange) and
SPHNeighborsHalo (partners, sent, received, ghost points, ghost lines). The driver prints, per
(N, P), the filter time as the max over ranks (min over repeats), the halo volume and the
exchange time, as a Markdown table (and a JSON line per run with --json).

The ranks are oversubscribed when P exceeds the cores (2 on the project's machine): those numbers
measure the cost of the halo and of the partition, not a speed-up. A hung pvbatch (loguru at exit)
is killed with SIGKILL after --timeout seconds.
"""
import argparse
import json
import os
import signal
import statistics
import subprocess
import sys
import time

HERE = os.path.dirname(os.path.abspath(__file__))


def worker(a):
    from paraview import servermanager
    from paraview.simple import DistributePoints, GenerateIds, LoadPlugin, XMLPolyDataReader
    from vtkmodules.vtkParallelCore import vtkMultiProcessController

    LoadPlugin(a.plugin, remote=False, ns=globals())
    ctrl = vtkMultiProcessController.GetGlobalController()
    rank = ctrl.GetLocalProcessId() if ctrl else 0
    ranks = ctrl.GetNumberOfProcesses() if ctrl else 1
    t0 = time.perf_counter()
    reader = XMLPolyDataReader(FileName=[a.vtp])
    spread = DistributePoints(Input=GenerateIds(Input=reader))
    spread.UpdatePipeline()
    t_spread = time.perf_counter() - t0
    f = globals()["SPHNeighbors"](Input=spread, Radius=a.radius, NumberOfThreads=a.threads)
    runs = []
    for k in range(a.repeat):
        f.SpacingSampleSize = 2000 + (k % 2)  # unused with Radius > 0: forces a new execution
        t1 = time.perf_counter()
        f.UpdatePipeline()
        wall = time.perf_counter() - t1
        out = f.GetClientSideObject().GetOutputDataObject(0)
        fd = out.GetFieldData()

        def value(name, c=0, default=None):
            arr = fd.GetArray(name)
            return default if arr is None else arr.GetComponent(0, c)

        ph = fd.GetArray("SPHNeighborsFilterPhaseSeconds")
        phases = [ph.GetComponent(0, c) for c in range(ph.GetNumberOfComponents())]
        halo = fd.GetArray("SPHNeighborsHalo")
        figures = {}
        if halo is not None:
            for c in range(halo.GetNumberOfComponents()):
                figures[halo.GetComponentName(c)] = int(halo.GetComponent(0, c))
        runs.append({
            "wall": wall,
            "filter": value("SPHNeighborsFilterSeconds"),
            "search": value("SPHNeighborsSearchSeconds"),
            "halo_seconds": value("SPHNeighborsHaloSeconds", default=0.0),
            "pairs": int(value("SPHNeighborsPairCount", default=0)),
            "points": out.GetNumberOfPoints(),
            "halo": figures,
            # counts back to their owners + NeighborCount + vertices + lines
            "output": sum(phases[3:6]),
            "backend": fd.GetAbstractArray("SPHNeighborsBackend").GetValue(0),
        })
    rss_kb = 0
    with open("/proc/self/status") as s:
        for line in s:
            if line.startswith("VmHWM:"):
                rss_kb = int(line.split()[1])
    result = {"rank": rank, "ranks": ranks, "spread_seconds": t_spread, "runs": runs,
              "peak_rss_mb": rss_kb / 1024.0}
    with open("%s.rank%d.json" % (a.out, rank), "w") as o:
        json.dump(result, o)
    ctrl.Barrier() if ctrl else None


def prepare(a):
    """Writes the damBreak frame of N particles as raw appended .vtp (float64 points)."""
    import numpy as np
    from vtkmodules.util.numpy_support import numpy_to_vtk
    from vtkmodules.vtkCommonCore import vtkPoints
    from vtkmodules.vtkCommonDataModel import vtkPolyData
    from vtkmodules.vtkIOXML import vtkXMLPolyDataWriter

    p = np.fromfile(a.raw, dtype="<f8").reshape(-1, 3)
    pd = vtkPolyData()
    pts = vtkPoints()
    pts.SetData(numpy_to_vtk(np.ascontiguousarray(p), deep=True))
    pd.SetPoints(pts)
    w = vtkXMLPolyDataWriter()
    w.SetFileName(a.vtp)
    w.SetInputData(pd)
    w.SetDataModeToAppended()
    w.EncodeAppendedDataOff()
    w.SetCompressorTypeToNone()
    sys.exit(0 if w.Write() == 1 else 1)


def run(cmd, timeout):
    p = subprocess.Popen(cmd, stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True,
                         start_new_session=True)
    try:
        out, _ = p.communicate(timeout=timeout)
        return p.returncode, out
    except subprocess.TimeoutExpired:
        os.killpg(p.pid, signal.SIGKILL)
        out, _ = p.communicate()
        return None, out


def driver(a):
    os.makedirs(a.work, exist_ok=True)
    env = dict(os.environ, DISPLAY="", OMPI_ALLOW_RUN_AS_ROOT="1", OMPI_ALLOW_RUN_AS_ROOT_CONFIRM="1",
               OMPI_MCA_rmaps_base_oversubscribe="1")
    rows = []
    t_all = time.time()
    for n in [int(x) for x in a.sizes.split(",")]:
        raw = os.path.join(a.work, "damBreak_%d.f64" % n)
        vtp = os.path.join(a.work, "damBreak_%d.vtp" % n)
        if not os.path.exists(raw):
            subprocess.check_call(["/usr/bin/python3", os.path.join(HERE, "..", "data", "generate.py"),
                                   "damBreak", str(n), raw])
        if not os.path.exists(vtp):
            rc, out = run([a.pvbatch, os.path.abspath(__file__), "--prepare", "--raw", raw,
                           "--vtp", vtp, "--plugin", a.plugin], a.timeout)
            if rc != 0:
                sys.exit("writing %s failed (%s):\n%s" % (vtp, rc, out))
        for p in [int(x) for x in a.ranks.split(",")]:
            stem = os.path.join(a.work, "result_%d_%d" % (n, p))
            for k in range(p):
                if os.path.exists("%s.rank%d.json" % (stem, k)):
                    os.remove("%s.rank%d.json" % (stem, k))
            threads = a.threads if a.threads > 0 else max(1, (os.cpu_count() or 1) // p)
            cmd = [a.mpirun, "--allow-run-as-root", "--oversubscribe", "-np", str(p), a.pvbatch,
                   "--symmetric", os.path.abspath(__file__), "--worker", "--vtp", vtp,
                   "--plugin", a.plugin, "--radius", str(a.radius), "--repeat", str(a.repeat),
                   "--threads", str(threads), "--out", stem]
            t0 = time.time()
            rc, out = run(cmd, a.timeout)
            elapsed = time.time() - t0
            files = ["%s.rank%d.json" % (stem, k) for k in range(p)]
            if not all(os.path.exists(f) for f in files):
                print("N=%d P=%d: %s after %.0f s, no figures from every rank; output tail:\n%s"
                      % (n, p, "hung (killed)" if rc is None else "exit %s" % rc, elapsed,
                         out[-3000:]), flush=True)
                rows.append({"n": n, "p": p, "failed": True, "elapsed": elapsed})
                continue
            res = [json.load(open(f)) for f in files]
            reps = len(res[0]["runs"])
            # per repeat: the max over ranks; then the min over repeats
            filt = [max(r["runs"][k]["filter"] for r in res) for k in range(reps)]
            srch = [max(r["runs"][k]["search"] for r in res) for k in range(reps)]
            hsec = [max(r["runs"][k]["halo_seconds"] for r in res) for k in range(reps)]
            wall = [max(r["runs"][k]["wall"] for r in res) for k in range(reps)]
            outp = [max(r["runs"][k]["output"] for r in res) for k in range(reps)]
            last = [r["runs"][-1] for r in res]
            row = {
                "n": n, "p": p, "elapsed": elapsed, "repeat": reps,
                "filter_min": min(filt), "filter_median": statistics.median(filt),
                "search_min": min(srch), "halo_seconds_min": min(hsec),
                "halo_seconds_median": statistics.median(hsec),
                "update_min": min(wall), "output_min": min(outp), "threads": threads,
                "pairs": sum(x["pairs"] for x in last),
                "own": [x["points"] - x["halo"].get("ghost points", 0) for x in last],
                "received": [x["halo"].get("received", 0) for x in last],
                "sent": [x["halo"].get("sent", 0) for x in last],
                "ghost_points": sum(x["halo"].get("ghost points", 0) for x in last),
                "ghost_lines": sum(x["halo"].get("ghost lines", 0) for x in last),
                "spread_max": max(r["spread_seconds"] for r in res),
                "peak_rss_mb": [round(r["peak_rss_mb"]) for r in res],
                "backend": last[0]["backend"],
            }
            rows.append(row)
            if a.json:
                print(json.dumps(row), flush=True)
            print("N=%d P=%d done in %.0f s" % (n, p, elapsed), flush=True)
    print()
    print("| N | ranks x threads | filter s (max over ranks; min / median of %d) | search s "
          "| halo exchange s (min / median) | output s | halo received per rank | received / own "
          "| pairs (non-ghost lines) | ghost points | ghost lines | peak RSS per rank MB |"
          % a.repeat)
    print("|---|---|---|---|---|---|---|---|---|---|---|---|")
    for r in rows:
        if r.get("failed"):
            print("| %d | %d | failed (see above) | | | | | | | | | |" % (r["n"], r["p"]))
            continue
        frac = sum(r["received"]) / max(1, sum(r["own"]))
        print("| %s | %d x %d | %.3f / %.3f | %.3f | %.3f / %.3f | %.3f | %s | %.2f %% | %s | %s | %s "
              "| %s |" % (
            "{:,}".format(r["n"]), r["p"], r["threads"], r["filter_min"], r["filter_median"],
            r["search_min"], r["halo_seconds_min"], r["halo_seconds_median"], r["output_min"],
            " / ".join("{:,}".format(x) for x in r["received"]), 100 * frac,
            "{:,}".format(r["pairs"]), "{:,}".format(r["ghost_points"]),
            "{:,}".format(r["ghost_lines"]), " / ".join(str(x) for x in r["peak_rss_mb"])))
    print("\nbackend %s; total %.0f s" % (rows[0].get("backend", "?") if rows else "?",
                                          time.time() - t_all))


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--plugin", required=True)
    ap.add_argument("--sizes", default="1000000,4000000")
    ap.add_argument("--ranks", default="1,2,4")
    ap.add_argument("--repeat", type=int, default=3)
    ap.add_argument("--radius", type=float, default=0.02)
    ap.add_argument("--work", default="/tmp/sphnb_parallel")
    ap.add_argument("--timeout", type=float, default=300)
    ap.add_argument("--pvbatch", default="pvbatch")
    ap.add_argument("--mpirun", default="mpirun")
    ap.add_argument("--threads", type=int, default=0,
                    help="CPU threads per rank (NumberOfThreads); 0: cores / ranks, at least 1")
    ap.add_argument("--json", action="store_true")
    ap.add_argument("--worker", action="store_true")
    ap.add_argument("--prepare", action="store_true")
    ap.add_argument("--raw", default="")
    ap.add_argument("--vtp", default="")
    ap.add_argument("--out", default="")
    a = ap.parse_args()
    if a.prepare:
        prepare(a)
    elif a.worker:
        worker(a)
    else:
        driver(a)


if __name__ == "__main__":
    main()

#!/usr/bin/env python3
"""ParaView processes that searched with the GLSL backend end cleanly (issue 12).

Run by the system Python, not pvbatch: every case starts ParaView processes,
kills them hard after --timeout seconds (a process stuck in loguru's signal
handler ignores SIGTERM) and fails on a hang, a signal, a non-zero status or
glibc's heap-corruption message. Cases:
  pvbatch-exit     a pvbatch script that ends in sys.exit(0), --runs times
  pvbatch-delete   the same after Delete() of the filter proxy
  pvbatch-end      the filter never deleted, the script simply ends
  pvbatch-frame    the issue's own script on a ../shared/data frame (skips
                   when absent)
  pvserver         pvpython connects to a pvserver, searches there, and
                   disconnects: the server ends with status 0
  gui-exit         the ParaView GUI under Xvfb searches, then File > Exit
                   (Ctrl+Q through XTEST)
  gui-close        the same, closed by the window manager's close message
                   (WM_DELETE_WINDOW), as a click on the title bar's X does
Each search is checked against the CPU backend's line count.
Exit codes: 0 pass, 1 fail, 77 skip.
"""
import argparse
import os
import signal
import socket
import subprocess
import sys
import tempfile
import time

SKIP = 77
CORRUPTION = ("corrupted", "double free", "free(): invalid", "malloc(): ",
              "Loguru caught a signal")


def search_script(plugin, csv, result, ending, remote=False):
    """A ParaView Python script: CPU then GLSL search of the bundled dam
    break; writes 'cpu_lines glsl_lines' to `result`, then ends as asked."""
    lines = [
        "from paraview.simple import *",
        "import sys",
        f"LoadPlugin({plugin!r}, remote={remote}, ns=globals())",
        f"table = CSVReader(FileName=[{csv!r}])",
        "pts = TableToPoints(Input=table, XColumn='x', YColumn='y', ZColumn='z')",
        "f = SPHNeighbors(Input=pts, Radius=0.02)",
        "f.Backend = 'CPU'",
        "cpu = servermanager.Fetch(f).GetNumberOfLines()",
        "f.Backend = 'GLSL'",
        "glsl = servermanager.Fetch(f).GetNumberOfLines()",
        f"open({result!r}, 'w').write('%d %d\\n' % (cpu, glsl))",
    ]
    if ending == "delete":
        lines += ["Delete(f)", "del f"]
    if ending in ("exit", "delete"):
        lines += ["sys.exit(0)"]
    return "\n".join(lines) + "\n"


def frame_script(plugin, frame, result):
    """The script of the issue, on a real TrixiParticles frame."""
    return "\n".join([
        "from paraview.simple import *",
        "import sys",
        f"LoadPlugin({plugin!r}, remote=False, ns=globals())",
        f"f = SPHNeighbors(Input=OpenDataFile({frame!r}))",
        "f.Radius = 0.048; f.Backend = 'CPU'",
        "cpu = servermanager.Fetch(f).GetNumberOfLines()",
        "f.Backend = 'GLSL'",
        "glsl = servermanager.Fetch(f).GetNumberOfLines()",
        f"open({result!r}, 'w').write('%d %d\\n' % (cpu, glsl))",
        "sys.exit(0)",
    ]) + "\n"


def start(cmd, env=None, **kw):
    return subprocess.Popen(cmd, stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True,
                            start_new_session=True, env=env, **kw)


def finish(proc, timeout, what):
    """Waits for `proc`; returns (returncode or None on a hang, output)."""
    try:
        out, _ = proc.communicate(timeout=timeout)
        return proc.returncode, out
    except subprocess.TimeoutExpired:
        os.killpg(proc.pid, signal.SIGKILL)
        out, _ = proc.communicate()
        print(f"FAIL: {what}: still running after {timeout:.0f} s (killed)")
        return None, out


def judge(what, rc, out, result):
    problems = []
    if rc is None:
        problems.append("hung")
    elif rc != 0:
        problems.append(f"signal {-rc}" if rc < 0 else f"status {rc}")
    bad = [c for c in CORRUPTION if c in out]
    if bad:
        problems.append(f"output has {bad}")
    if not os.path.exists(result):
        problems.append("the script did not finish its search")
    else:
        cpu, glsl = (int(v) for v in open(result).read().split())
        if cpu != glsl or cpu == 0:
            problems.append(f"GLSL gave {glsl} lines, CPU {cpu}")
    if problems:
        print(out[-4000:])
        print(f"FAIL: {what}: " + "; ".join(problems))
        return False
    print(f"ok: {what}")
    return True


def glsl_available(a, work):
    """Skips (77) on a machine where the GLSL backend cannot start."""
    probe = os.path.join(work, "probe.py")
    open(probe, "w").write("\n".join([
        "from paraview.simple import *",
        f"LoadPlugin({a.plugin!r}, remote=False, ns=globals())",
        "f = SPHNeighbors(Input=PointSource(NumberOfPoints=10), Radius=0.5)",
        "f.Backend = 'GLSL'",
        "f.UpdatePipeline()",
    ]) + "\n")
    rc, out = finish(start([a.pvbatch, probe], env=headless_env()), a.timeout, "GLSL probe")
    if rc == 0 and "GLSL" in out and ("EGL" in out or "unavailable" in out.lower()):
        print(out[-2000:])
        print("SKIP: the GLSL backend is not available here")
        sys.exit(SKIP)


def headless_env():
    env = dict(os.environ)
    env["DISPLAY"] = ""
    env["PYTHONDONTWRITEBYTECODE"] = "1"
    return env


def run_pvbatch(a, work, ending, runs):
    ok = True
    for run in range(runs):
        result = os.path.join(work, f"result_{ending}_{run}")
        script = os.path.join(work, f"exit_{ending}.py")
        open(script, "w").write(search_script(a.plugin, a.csv, result, ending))
        rc, out = finish(start([a.pvbatch, script], env=headless_env()), a.timeout,
                         f"pvbatch ({ending}) run {run + 1}")
        ok &= judge(f"pvbatch ({ending}) run {run + 1} of {runs}", rc, out, result)
    return ok


def run_frame(a, work):
    frame = os.path.join(a.shared_data, "trixiparticles", "fluid_1_0.vtu")
    if not os.path.exists(frame):
        print(f"SKIP: {frame} not found (set --shared-data)")
        sys.exit(SKIP)
    result = os.path.join(work, "result_frame")
    script = os.path.join(work, "exit_frame.py")
    open(script, "w").write(frame_script(a.plugin, frame, result))
    rc, out = finish(start([a.pvbatch, script], env=headless_env()), a.timeout, "pvbatch frame")
    return judge("pvbatch on fluid_1_0.vtu, sys.exit(0)", rc, out, result)


def free_port():
    s = socket.socket()
    s.bind(("localhost", 0))
    port = s.getsockname()[1]
    s.close()
    return port


def run_pvserver(a, work):
    port = free_port()
    server = start([a.pvserver, f"--server-port={port}"], env=headless_env())
    deadline = time.time() + a.timeout
    while time.time() < deadline:  # wait until it listens
        with socket.socket() as s:
            if s.connect_ex(("localhost", port)) == 0:
                break
        if server.poll() is not None:
            break
        time.sleep(0.2)
    result = os.path.join(work, "result_pvserver")
    script = os.path.join(work, "client.py")
    body = search_script(a.plugin, a.csv, result, "end", remote=True)
    body = body.replace("from paraview.simple import *\n",
                        f"from paraview.simple import *\nConnect('localhost', {port})\n", 1)
    open(script, "w").write(body + "Disconnect()\n")
    rc_client, out_client = finish(start([a.pvpython, script], env=headless_env()), a.timeout,
                                   "pvpython client")
    rc_server, out_server = finish(server, a.timeout, "pvserver after the client disconnected")
    ok = judge("pvserver ended after the client disconnected", rc_server, out_server, result)
    if rc_client != 0:
        print(out_client[-3000:])
        print(f"FAIL: the pvpython client ended with {rc_client}")
        ok = False
    return ok


def start_xvfb(attempts=3):
    """An Xvfb on a free display, checked to accept a client before it is
    handed out: a CI run once had ParaView find no server on the display
    Xvfb had just reported (plugin_gui_periodic, "could not connect to
    display :0"), so a server that is gone or refuses is replaced."""
    from Xlib import display as xdisplay
    for attempt in range(attempts):
        read_fd, write_fd = os.pipe()
        xvfb = subprocess.Popen(["Xvfb", "-displayfd", str(write_fd), "-screen", "0",
                                 "1280x1024x24", "-nolisten", "tcp"], pass_fds=(write_fd,),
                                stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
        os.close(write_fd)
        number = b""
        while not number.endswith(b"\n"):
            chunk = os.read(read_fd, 16)
            if not chunk:
                break
            number += chunk
        os.close(read_fd)
        name = ":" + number.decode().strip()
        try:
            if xvfb.poll() is None and number.strip():
                xdisplay.Display(name).close()
                return xvfb, name
        except Exception as e:  # Xlib's connection errors have no common base
            print("Xvfb on %s refused a client (%s); starting another" % (name, e), flush=True)
        stop_xvfb(xvfb)
    raise RuntimeError("Xvfb: no display accepted a client after %d starts" % attempts)


def stop_xvfb(xvfb):
    """Stops an Xvfb so that it removes its lock file and socket: one killed
    outright leaves them, and two servers starting later can both take that
    display's stale lock (-displayfd), one then losing its socket (a CI run:
    plugin_gui_periodic's ParaView could not connect to the display its
    checked Xvfb had reported)."""
    xvfb.terminate()
    try:
        xvfb.wait(timeout=10)
    except subprocess.TimeoutExpired:
        xvfb.kill()
        xvfb.wait()


def mapped_windows(display, word):
    """Mapped top-level windows whose title holds `word`."""
    found = []
    for w in display.screen().root.query_tree().children:
        try:
            name = w.get_wm_name() or ""
            attrs = w.get_attributes()
        except Exception:  # a window that went away meanwhile
            continue
        if word in name and attrs.map_state != 0:
            found.append((name, w))
    return found


def ask_to_close(display, window):
    """What a window manager sends when the title bar's X is clicked."""
    from Xlib import X, protocol
    protocols = display.intern_atom("WM_PROTOCOLS")
    delete = display.intern_atom("WM_DELETE_WINDOW")
    event = protocol.event.ClientMessage(window=window, client_type=protocols,
                                         data=(32, [delete, X.CurrentTime, 0, 0, 0]))
    window.send_event(event)
    display.sync()


def press_ctrl_q(display, window):
    from Xlib import X, XK
    from Xlib.ext import xtest
    window.set_input_focus(X.RevertToParent, X.CurrentTime)
    display.sync()
    time.sleep(0.5)
    ctrl = display.keysym_to_keycode(XK.string_to_keysym("Control_L"))
    q = display.keysym_to_keycode(XK.string_to_keysym("q"))
    for key, kind in ((ctrl, X.KeyPress), (q, X.KeyPress), (q, X.KeyRelease),
                      (ctrl, X.KeyRelease)):
        xtest.fake_input(display, kind, key)
        display.sync()
        time.sleep(0.05)


def paraview_window(display):
    mains = [w for name, w in mapped_windows(display, "ParaView") if "Welcome" not in name]
    return mains[0] if mains else None


def run_gui(a, work, how):
    from Xlib import display as xdisplay
    xvfb, name = start_xvfb()
    try:
        result = os.path.join(work, f"result_gui_{how}")
        script = os.path.join(work, f"gui_{how}.py")
        body = search_script(a.plugin, a.csv, result, "end")
        open(script, "w").write(body + "Show(f)\nRender()\n")
        # A private settings folder without the welcome dialog (a modal
        # dialog that can take the keyboard focus from the main window).
        home = os.path.join(work, "home")
        config = os.path.join(home, ".config", "ParaView")
        os.makedirs(config, exist_ok=True)
        open(os.path.join(config, "ParaView5.11.0.ini"), "w").write(
            "[General]\nGeneralSettings.ShowWelcomeDialog=false\n")
        env = dict(os.environ, DISPLAY=name, PYTHONDONTWRITEBYTECODE="1", HOME=home,
                   XDG_CONFIG_HOME=os.path.join(home, ".config"))
        gui = start([a.paraview, f"--script={script}"], env=env)
        deadline = time.time() + a.timeout
        while not os.path.exists(result) and time.time() < deadline and gui.poll() is None:
            time.sleep(0.3)
        time.sleep(2.0)  # let Show/Render finish and the event loop idle
        d = xdisplay.Display(name)
        # A first start shows the welcome dialog: close it as a user would.
        for _, dialog in mapped_windows(d, "Welcome"):
            ask_to_close(d, dialog)
        time.sleep(1.0)
        window = paraview_window(d)
        if window is None or gui.poll() is not None:
            rc, out = finish(gui, 5, "paraview")
            return judge(f"GUI ({how})", rc, out + "\nno window",
                         result)
        # Under load the first request can arrive before the window takes
        # keyboard focus: ask again while the main window is still mapped.
        # A teardown that hangs has unmapped it, so it still times out below.
        for attempt in range(6):
            for _, dialog in mapped_windows(d, "Welcome"):  # it may come late
                ask_to_close(d, dialog)
            if how == "exit":  # File > Exit is Ctrl+Q
                press_ctrl_q(d, window)
            else:
                ask_to_close(d, window)
            waited = time.time() + 5.0
            while time.time() < waited and gui.poll() is None:
                time.sleep(0.2)
            if gui.poll() is not None or paraview_window(d) is None:
                break
            names = [n for n, _ in mapped_windows(d, "")]
            print(f"{how}: main window still open after request {attempt + 1} (windows: "
                  f"{names}), asking again")
        d.close()
        rc, out = finish(gui, a.timeout, f"paraview after {how}")
        return judge(f"GUI closed by {'File > Exit' if how == 'exit' else 'WM_DELETE_WINDOW'}",
                     rc, out, result)
    finally:
        stop_xvfb(xvfb)


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--case", required=True, choices=["pvbatch-exit", "pvbatch-delete",
                    "pvbatch-end", "pvbatch-frame", "pvserver", "gui-exit", "gui-close"])
    ap.add_argument("--plugin", required=True)
    ap.add_argument("--csv", required=True, help="data/dam_break_10k.csv")
    ap.add_argument("--shared-data", default="")
    ap.add_argument("--work", required=True)
    ap.add_argument("--runs", type=int, default=1)
    ap.add_argument("--timeout", type=float, default=60)
    ap.add_argument("--pvbatch", default="pvbatch")
    ap.add_argument("--pvpython", default="pvpython")
    ap.add_argument("--pvserver", default="pvserver")
    ap.add_argument("--paraview", default="paraview")
    a = ap.parse_args()
    os.makedirs(a.work, exist_ok=True)
    work = tempfile.mkdtemp(prefix=a.case + "_", dir=a.work)
    glsl_available(a, work)
    if a.case.startswith("pvbatch-") and a.case != "pvbatch-frame":
        ok = run_pvbatch(a, work, a.case.split("-")[1], a.runs)
    elif a.case == "pvbatch-frame":
        ok = run_frame(a, work)
    elif a.case == "pvserver":
        ok = run_pvserver(a, work)
    else:
        ok = run_gui(a, work, a.case.split("-")[1])
    print(f"{a.case}: {'passed' if ok else 'FAILED'}")
    return 0 if ok else 1


if __name__ == "__main__":
    sys.exit(main())

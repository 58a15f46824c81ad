"""``make view`` / ``make view-web``: a run's recording in the Rerun viewer.

    python tools/view.py native RUN      the native viewer (needs a display)
    python tools/view.py web RUN         the web viewer, served on 127.0.0.1 only

Without RUN, or with a run that has no recording, it lists the recorded runs. Without a display
the native viewer cannot start: it says so and points to ``make view-web``. The web viewer runs
in its own process group, which is stopped whole when this process stops (Ctrl-C, SIGTERM, or
the end of make), so no server is left on its ports.
"""

import os
import signal
import subprocess
import sys
from pathlib import Path

import psutil

from armlib.pipeline.paths import REPORTS

#: The reports folder (ARMLIB_REPORTS overrides it, as the pipeline's --out does).
OUT = Path(os.environ.get("ARMLIB_REPORTS") or REPORTS)
RUNS = OUT / "runs"
#: The multi-DOF study's executions, each with the recording of one run: RUN=dof-n<links>
DOF = OUT / "dof"
#: The closed loop's execution, with the recording of one loop: RUN=closedloop
CLOSED_LOOP = OUT / "closedloop"
RERUN = Path(sys.executable).parent / "rerun"
WEB_PORT, DATA_PORT = 9090, 9876


def _recordings() -> dict[str, Path]:
    """Every recording by its RUN name: the single runs', the multi-DOF study's and the closed
    loop's."""
    found = {p.name: p / "recording.rrd" for p in RUNS.glob("*")}
    found |= {f"dof-{p.name}": p / "recording.rrd" for p in DOF.glob("*")}
    found["closedloop"] = CLOSED_LOOP / "recording.rrd"
    return {name: path for name, path in sorted(found.items()) if path.is_file()}


def _runs() -> list[str]:
    return list(_recordings())


def _usage(mode: str, run: str) -> int:
    runs = _runs()
    target = "view" if mode == "native" else "view-web"
    if not runs:
        print(f"no recordings under {RUNS} or {DOF}: run `make report` first")
    else:
        what = f"no recording for RUN={run}" if run else "which run?"
        print(f"{what}; usage: make {target} RUN=<run>, one of: {' '.join(runs)}")
    return 2


def main(mode: str, run: str) -> int:
    rrd = _recordings().get(run)
    if not run or rrd is None:
        return _usage(mode, run)
    env = os.environ | {"RERUN_ANALYTICS": "0"}
    if mode == "native":
        if not (os.environ.get("DISPLAY") or os.environ.get("WAYLAND_DISPLAY")):
            print("no display here (neither DISPLAY nor WAYLAND_DISPLAY is set): use "
                  f"`make view-web RUN={run}` and open the address it prints")
            return 2
        return subprocess.call([str(RERUN), str(rrd)], env=env)
    url = (f"http://127.0.0.1:{WEB_PORT}/?url=rerun%2Bhttp%3A%2F%2F127.0.0.1%3A{DATA_PORT}"
           "%2Fproxy&renderer=webgl")
    print(f"[view-web] {run}: open {url}  (Ctrl-C stops the server)", flush=True)
    proc = subprocess.Popen(
        [str(RERUN), str(rrd), "--web-viewer", "--bind", "127.0.0.1",
         "--web-viewer-port", str(WEB_PORT), "--port", str(DATA_PORT), "--renderer", "webgl"],
        env=env, start_new_session=True, stdout=subprocess.DEVNULL)

    def stop(signum, _frame):
        raise KeyboardInterrupt

    signal.signal(signal.SIGTERM, stop)
    signal.signal(signal.SIGINT, stop)  # even where it came ignored (a job started with & by a
    # shell without job control inherits SIGINT ignored, and Python then keeps it so)
    try:
        return proc.wait()
    except KeyboardInterrupt:
        return 0
    finally:
        _stop_whole(proc)
        print("[view-web] server stopped")


def _stop_whole(proc: subprocess.Popen) -> None:
    """SIGTERM the server and every descendant (one that left the process group too: none may
    keep the ports, or this process's output, open); after 5 s SIGKILL what is left."""
    try:
        tree = [psutil.Process(proc.pid)]
        tree += tree[0].children(recursive=True)
    except psutil.Error:
        tree = []
    for p in tree:
        try:
            p.terminate()
        except psutil.Error:
            pass
    _, alive = psutil.wait_procs(tree, timeout=5)
    for p in alive:
        try:
            p.kill()
        except psutil.Error:
            pass
    proc.wait()


if __name__ == "__main__":
    sys.exit(main(sys.argv[1], sys.argv[2] if len(sys.argv) > 2 else ""))

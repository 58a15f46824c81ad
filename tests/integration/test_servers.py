"""The servers a user starts: `make lab` (Jupyter Lab) and `make view-web` (the Rerun web
viewer) serve on 127.0.0.1 only, headless and as root, and stop whole when stopped."""

import json
import os
import re
import signal
import socket
import subprocess
import sys
import time
import urllib.request

import pytest
from helpers import ROOT, free_port, listening

TOOLS = ROOT / "tools"




def _other_address() -> str | None:
    """An address of this machine that is not loopback, if it has one."""
    try:
        with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as s:
            s.connect(("192.0.2.1", 9))  # no packet is sent: this only picks a route
            address = s.getsockname()[0]
    except OSError:
        return None
    return None if address.startswith("127.") else address


def _git_status() -> str:
    return subprocess.run(["git", "-C", str(ROOT), "status", "--porcelain", "notebooks"],
                          capture_output=True, text=True).stdout


def test_lab_serves_the_notebooks_on_loopback_with_the_project_kernel(tmp_path):
    port = free_port()
    before = _git_status()
    proc = subprocess.Popen([sys.executable, str(TOOLS / "lab.py")], stdout=subprocess.PIPE,
                            stderr=subprocess.STDOUT, text=True, cwd=ROOT,
                            env=os.environ | {"PORT": str(port)}, start_new_session=True)
    try:
        url, deadline, seen = None, time.monotonic() + 120, []
        for line in proc.stdout:
            seen.append(line)
            if found := re.search(rf"(http://127\.0\.0\.1:{port}/lab\?token=\w+)", line):
                url = found.group(1)
                break
            assert time.monotonic() < deadline, "".join(seen)
        assert url, "".join(seen)
        token = url.split("token=")[1]
        api = f"http://127.0.0.1:{port}/api"
        while not listening(port):  # the URL is printed a moment before the socket accepts
            assert time.monotonic() < deadline and proc.poll() is None
            time.sleep(0.2)
        with urllib.request.urlopen(f"{api}/contents/estimate.py?type=notebook&content=1&"
                                    f"token={token}", timeout=30) as r:
            nb = json.loads(r.read())
        assert nb["type"] == "notebook"  # the .py source, opened as a notebook (jupytext)
        cells = nb["content"]["cells"]
        assert any("parameters" in c["metadata"].get("tags", []) for c in cells)
        with urllib.request.urlopen(f"{api}/kernelspecs?token={token}", timeout=30) as r:
            assert json.loads(r.read())["default"] == "armlib"
        other = _other_address()
        if other is not None:
            with socket.socket() as s:
                s.settimeout(1)
                assert s.connect_ex((other, port)) != 0  # not reachable from outside
    finally:
        os.killpg(proc.pid, signal.SIGTERM)
        proc.wait(timeout=30)
    assert not listening(port)
    assert _git_status() == before  # exploring changes no tracked file


def test_view_without_a_display_points_to_view_web(built):
    _, out, _ = built
    env = {k: v for k, v in os.environ.items() if k not in ("DISPLAY", "WAYLAND_DISPLAY")}
    env["ARMLIB_REPORTS"] = str(out)
    view = [sys.executable, str(TOOLS / "view.py"), "native"]
    proc = subprocess.run([*view, "nope"], capture_output=True, text=True, cwd=ROOT, env=env,
                          timeout=60)
    assert proc.returncode == 2  # an unknown run: the runs there are listed
    assert proc.stdout.startswith("no recording for RUN=nope; usage: make view RUN=<run>, one "
                                  "of: closedloop dof-n3 free-enkf-20 ")  # every recording
    proc = subprocess.run([*view, "free-enkf-20"], capture_output=True, text=True, cwd=ROOT,
                          env=env, timeout=60)
    assert proc.returncode == 2
    assert proc.stdout.strip() == ("no display here (neither DISPLAY nor WAYLAND_DISPLAY is "
                                   "set): use `make view-web RUN=free-enkf-20` and open the "
                                   "address it prints")


def test_view_web_serves_on_loopback_and_stops_whole(built):
    _, out, _ = built
    if listening(9090) or listening(9876):
        pytest.skip("the viewer's ports are in use by another program")
    proc = subprocess.Popen([sys.executable, str(TOOLS / "view.py"), "web", "free-enkf_sr-30"],
                            stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True,
                            cwd=ROOT, start_new_session=True,
                            env=os.environ | {"ARMLIB_REPORTS": str(out)})
    try:
        deadline = time.monotonic() + 60
        while not (listening(9090) and listening(9876)):
            assert time.monotonic() < deadline and proc.poll() is None
            time.sleep(0.5)
        with urllib.request.urlopen("http://127.0.0.1:9090/", timeout=10) as r:
            assert r.status == 200
    finally:
        os.kill(proc.pid, signal.SIGINT)  # as Ctrl-C in make's terminal
        out, _ = proc.communicate(timeout=30)
    assert "server stopped" in out
    time.sleep(1)
    assert not listening(9090) and not listening(9876)

"""Show a Rerun recording in the real web viewer (headless Chromium) and screenshot it.

`screenshot_recording` starts ``rerun FILE --web-viewer`` bound to 127.0.0.1 on two free ports
(anonymous analytics off), opens the viewer page in Debian's ``/usr/bin/chromium`` driven by
Playwright with WebGL on the software renderer (SwiftShader), waits until the canvas has drawn
something and stopped changing, saves a PNG and stops the server again, always, also when
anything on the way fails. Every request that does not go to 127.0.0.1 is recorded and aborted.
"""

from __future__ import annotations

import contextlib
import io
import os
import signal
import subprocess
import sys
import time
import urllib.error
import urllib.request
from collections.abc import Iterator
from pathlib import Path
from typing import Any
from urllib.parse import quote

import numpy as np
from browsercheck import CHROMIUM, CHROMIUM_ARGS, _require_chromium
from helpers import free_port

#: browsercheck's flags, with 127.0.0.1 exempt from the no-DNS rule and WebGL on ANGLE over
#: SwiftShader (``--disable-gpu`` would turn WebGL off).
VIEWER_ARGS = [
    "--host-resolver-rules=MAP * ~NOTFOUND, EXCLUDE localhost, EXCLUDE 127.0.0.1"
    if a.startswith("--host-resolver-rules=") else a
    for a in CHROMIUM_ARGS
    if a != "--disable-gpu"
] + [
    "--use-gl=angle",
    "--use-angle=swiftshader",
    "--enable-unsafe-swiftshader",
    "--ignore-gpu-blocklist",
]

_LOCAL_PREFIXES = ("http://127.0.0.1:", "ws://127.0.0.1:", "data:", "blob:", "about:")

# The first canvas's size in device pixels, or null if there is none.
_CANVAS_JS = """
() => {
  const c = document.querySelector("canvas");
  if (!c) { return null; }
  return { width: c.width, height: c.height };
}
"""


def _rerun_cli() -> str:
    exe = Path(sys.executable).parent / "rerun"
    if not exe.exists():
        raise RuntimeError(f"rerun CLI not found at {exe}")
    return str(exe)


def _wait_http(url: str, proc: subprocess.Popen[bytes], timeout_s: float) -> None:
    """Poll ``url`` until it answers; RuntimeError if the server exits or the time runs out."""
    deadline = time.monotonic() + timeout_s
    while time.monotonic() < deadline:
        if proc.poll() is not None:
            raise RuntimeError(f"rerun exited with {proc.returncode} before serving {url}")
        try:
            with urllib.request.urlopen(url, timeout=2):
                return
        except (urllib.error.URLError, OSError):
            time.sleep(0.2)
    raise RuntimeError(f"rerun did not serve {url} within {timeout_s} s")


@contextlib.contextmanager
def serve(recording: str | os.PathLike[str], *, timeout_s: float = 30.0) -> Iterator[str]:
    """Serve ``recording`` with the rerun web viewer on 127.0.0.1; yields the viewer URL.

    The server runs in its own process group, which is terminated (then killed) on exit.
    """
    path = Path(recording).resolve()
    if not path.is_file():
        raise FileNotFoundError(path)
    web_port, grpc_port = free_port(), free_port()
    while grpc_port == web_port:
        grpc_port = free_port()
    cmd = [_rerun_cli(), str(path), "--web-viewer", "--bind", "127.0.0.1",
           "--web-viewer-port", str(web_port), "--port", str(grpc_port), "--renderer", "webgl"]
    env = {**os.environ, "RERUN_ANALYTICS": "0"}
    proc = subprocess.Popen(cmd, env=env, stdin=subprocess.DEVNULL, stdout=subprocess.DEVNULL,
                            stderr=subprocess.DEVNULL, start_new_session=True)
    try:
        _wait_http(f"http://127.0.0.1:{web_port}/", proc, timeout_s)
        source = quote(f"rerun+http://127.0.0.1:{grpc_port}/proxy", safe="")
        yield f"http://127.0.0.1:{web_port}/?url={source}&renderer=webgl"
    finally:
        _stop(proc)


def _stop(proc: subprocess.Popen[bytes]) -> None:
    """Terminate ``proc``'s process group (it was started in a new session), then kill it."""
    if proc.poll() is not None:
        return
    with contextlib.suppress(ProcessLookupError):
        os.killpg(proc.pid, signal.SIGTERM)
    try:
        proc.wait(timeout=5)
    except subprocess.TimeoutExpired:
        with contextlib.suppress(ProcessLookupError):
            os.killpg(proc.pid, signal.SIGKILL)
        proc.wait(timeout=5)


def _pixels(png: bytes) -> np.ndarray:
    """The PNG as an (H, W, 3) int16 array."""
    from PIL import Image

    return np.asarray(Image.open(io.BytesIO(png)).convert("RGB"), dtype=np.int16)


#: The fraction of non-background pixels of a rendered recording (lines, points and text); the
#: test asserts it (the viewer's empty layout, panels without data, already reaches it).
MIN_INK = 0.02
#: The fraction of coloured pixels once the recording's data is drawn: the plots' red, blue and
#: purple lines and the ensembles' points (about 0.023 at 960 x 600 for the test's run). The
#: viewer's own layout is grey: its panels without data show under 0.002, the sources list
#: with its blue selection 0.008. The wait below ends once the data shows and stops growing;
#: the test asserts it.
DATA_INK = 0.015


def _data_ink(png: bytes) -> float:
    """Fraction of clearly coloured pixels (channels apart by more than 60 of 255)."""
    px = _pixels(png)
    return float(np.mean(px.max(axis=-1) - px.min(axis=-1) > 60))


def _ink(png: bytes) -> float:
    """Fraction of pixels that differ clearly from the most common colour (0.0 = blank)."""
    flat = _pixels(png).reshape(-1, 3)
    values, counts = np.unique(flat, axis=0, return_counts=True)
    background = values[np.argmax(counts)]
    return float(np.mean(np.abs(flat - background).sum(axis=1) > 30))


def screenshot_recording(
    recording: str | os.PathLike[str],
    screenshot_path: str | os.PathLike[str],
    *,
    viewport: tuple[int, int] = (960, 600),
    timeout_s: float = 120.0,
    settle_s: float = 2.0,
) -> dict[str, Any]:
    """Open ``recording`` in the rerun web viewer, wait for it to render, save a PNG.

    Waits for a ``<canvas>``, then takes screenshots ``settle_s`` apart until the data shows
    (``DATA_INK``) and has stopped growing (two in a row within 5 % of each other; the viewer
    never stops repainting, so whole screenshots never agree), or ``timeout_s`` has passed,
    and saves the last one. Software WebGL is slow (each screenshot takes seconds): the
    viewport is small. Returns ``url``, ``canvas`` (its width and height, or None), ``ink``
    (fraction of non-background pixels), ``data_ink`` (of coloured ones),
    ``external_requests`` (aborted), ``console_errors``, ``screenshot`` and ``seconds``.
    Raises RuntimeError if ``/usr/bin/chromium`` is missing; the server is stopped in any case.
    """
    _require_chromium()
    from playwright.sync_api import sync_playwright

    shot = Path(screenshot_path)
    shot.parent.mkdir(parents=True, exist_ok=True)
    external: list[str] = []
    console_errors: list[str] = []
    started = time.monotonic()

    def on_route(route: Any) -> None:
        url = route.request.url
        if url.startswith(_LOCAL_PREFIXES):
            route.continue_()
        else:
            external.append(url)
            route.abort("blockedbyclient")

    with serve(recording) as url, sync_playwright() as pw:
        browser = pw.chromium.launch(executable_path=CHROMIUM, args=VIEWER_ARGS, headless=True)
        try:
            context = browser.new_context(
                viewport={"width": viewport[0], "height": viewport[1]}, service_workers="block"
            )
            context.route("**/*", on_route)
            page = context.new_page()
            page.on("console", lambda m: m.type == "error" and console_errors.append(m.text))
            page.on("pageerror", lambda e: console_errors.append(f"pageerror: {e}"))
            page.goto(url, wait_until="load", timeout=timeout_s * 1000)
            page.wait_for_selector("canvas", state="attached", timeout=timeout_s * 1000)
            deadline = started + timeout_s
            png = page.screenshot()
            data = _data_ink(png)
            while time.monotonic() < deadline:
                time.sleep(settle_s)
                png, before = page.screenshot(), data
                data = _data_ink(png)
                if data > DATA_INK and abs(data - before) <= 0.05 * data:
                    break
            shot.write_bytes(png)
            canvas = page.evaluate(_CANVAS_JS)
            context.close()
        finally:
            browser.close()
    return {
        "url": url,
        "canvas": canvas,
        "ink": _ink(png),
        "data_ink": _data_ink(png),
        "external_requests": external,
        "console_errors": console_errors,
        "screenshot": str(shot),
        "seconds": round(time.monotonic() - started, 1),
    }


if __name__ == "__main__":  # python tests/viewercheck.py RECORDING.rrd OUT.png
    print(screenshot_recording(sys.argv[1], sys.argv[2]))

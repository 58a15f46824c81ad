"""Open an exported HTML report in headless Chromium and report what a reader would see.

`check_page` loads the file from disk (a ``file://`` URL) in Debian's ``/usr/bin/chromium``,
driven by Playwright's Python package, with every request that is not ``file:`` or ``data:``
recorded and aborted, so nothing leaves the machine. It waits for MathJax (2 or 3, if the page
has it) to finish typesetting, takes a full-page screenshot and returns what it found: requests,
console errors, images, typeset math, text and tables.
"""

from __future__ import annotations

import os
import re
import time
from pathlib import Path
from typing import Any

CHROMIUM = "/usr/bin/chromium"

#: Headless Chromium on a machine without a display or network: without the
#: background-networking flags Chromium keeps trying (and failing) to reach Google's hosts.
CHROMIUM_ARGS = [
    "--headless",
    "--no-sandbox",
    "--disable-gpu",
    "--disable-quic",
    "--no-first-run",
    "--disable-background-networking",
    "--disable-component-update",
    "--disable-sync",
    # Belt and braces: no DNS look-up at all, whatever slips past the request routing.
    "--host-resolver-rules=MAP * ~NOTFOUND, EXCLUDE localhost",
]

_LOCAL_SCHEMES = ("file:", "data:", "blob:", "about:")

# Resolves once MathJax (if any) has typeset the page, or after `timeoutMs`.
_WAIT_FOR_MATHJAX_JS = """
async (timeoutMs) => {
  const started = performance.now();
  const sleep = (ms) => new Promise((r) => setTimeout(r, ms));
  const timeout = new Promise((r) => setTimeout(() => r("timeout"), timeoutMs));
  const MJ = window.MathJax;
  if (!MJ) { return "absent"; }
  if (MJ.startup && MJ.startup.promise) {            // MathJax 3
    return Promise.race([MJ.startup.promise.then(() => "done"), timeout]);
  }
  // MathJax 2: the inlined library may not have created MathJax.Hub yet
  while (!(window.MathJax && window.MathJax.Hub && window.MathJax.Hub.Queue)) {
    if (performance.now() - started > timeoutMs) { return "timeout"; }
    await sleep(20);
  }
  const Hub = window.MathJax.Hub;
  // The startup sequence (typeset included) is already on Hub's queue: this runs after it.
  // (Braces matter: a MathJax callback that returns a callback object is waited for.)
  const done = new Promise((resolve) => {
    Hub.Queue(() => { resolve(window.MathJax.isReady ? "done" : "not-ready"); });
  });
  return Promise.race([done, timeout]);
}
"""

# Collects everything check_page reports from the rendered DOM.
_COLLECT_JS = r"""
() => {
  const images = Array.from(document.images).map((img) => ({
    src_prefix: (img.getAttribute("src") || "").slice(0, 40),
    naturalWidth: img.naturalWidth,
    naturalHeight: img.naturalHeight,
    complete: img.complete,
  }));

  // Cell text as shown: without MathJax's hidden copies (assistive MathML, preview, TeX source).
  const cellText = (cell) => {
    const clone = cell.cloneNode(true);
    clone.querySelectorAll("script, style, .MJX_Assistive_MathML, .MathJax_Preview")
      .forEach((el) => el.remove());
    return clone.textContent.replace(/\s+/g, " ").trim();
  };
  const tables = Array.from(document.querySelectorAll("table")).map((t) =>
    Array.from(t.rows).map((row) => Array.from(row.cells).map(cellText)));

  // MathJax 2 output containers (HTML-CSS, CommonHTML, SVG, NativeMML, PreviewHTML) and
  // MathJax 3's <mjx-container>.
  const OUTPUT = [
    "span.MathJax", "div.MathJax_Display", "span.MathJax_CHTML", "span.MathJax_SVG",
    "span.MathJax_MathML", "div.MathJax_MathML", "span.MathJax_PHTML", "mjx-container",
  ].join(",");
  const containers = document.querySelectorAll(OUTPUT).length;
  let jax = 0;
  if (window.MathJax && window.MathJax.Hub && window.MathJax.Hub.getAllJax) {
    jax = window.MathJax.Hub.getAllJax().length;
  } else if (window.MathJax && window.MathJax.startup && window.MathJax.startup.document) {
    jax = Array.from(window.MathJax.startup.document.math).length;
  }
  const errors = document.querySelectorAll(
    ".MathJax_Error, merror, mjx-merror, [data-mjx-error]").length;

  // TeX left in visible text outside code and math output: the delimiters '$', '\(' and '\['
  // and control words such as '\omega' (markdown turns an unprotected '\(' into '(').
  const SKIP = "script, style, pre, code, textarea, " + OUTPUT +
      ", .MathJax_Preview, .MJX_Assistive_MathML, math";
  const walker = document.createTreeWalker(document.body, NodeFilter.SHOW_TEXT);
  let rawTex = 0;
  const rawSamples = [];
  for (let node = walker.nextNode(); node; node = walker.nextNode()) {
    const el = node.parentElement;
    if (!el || el.closest(SKIP)) { continue; }
    if (el.checkVisibility && !el.checkVisibility()) { continue; }
    const hits = node.data.match(/\$|\\\(|\\\[|\\[A-Za-z]+/g);
    if (hits) {
      rawTex += hits.length;
      if (rawSamples.length < 5) { rawSamples.push(node.data.trim().slice(0, 80)); }
    }
  }

  return {
    images,
    tables,
    math: { count: jax, containers, errors, raw_tex: rawTex, raw_samples: rawSamples },
    text: document.body ? document.body.innerText : "",
    title: document.title,
  };
}
"""


def _require_chromium() -> None:
    if not (os.path.isfile(CHROMIUM) and os.access(CHROMIUM, os.X_OK)):
        raise RuntimeError(
            f"{CHROMIUM} not found: install Debian's Chromium with `apt-get install -y chromium`"
        )


def check_page(
    html_path: str | os.PathLike[str],
    screenshot_path: str | os.PathLike[str],
    *,
    timeout_s: float = 30.0,
    viewport: tuple[int, int] = (1200, 900),
) -> dict[str, Any]:
    """Render ``html_path`` offline in headless Chromium and describe the result.

    The page is opened from disk as a ``file://`` URL. Every request whose scheme is not
    ``file:``/``data:`` is recorded and aborted; the function waits for the ``load`` event, for
    MathJax (if present) to finish typesetting and for web fonts, then saves a full-page PNG to
    ``screenshot_path``.

    Returns a dict with:

    - ``external_requests``: URLs of all requests (WebSockets included) whose scheme is not
      ``file:``/``data:``; all of them were aborted;
    - ``local_requests``: ``file:`` URLs requested besides the page itself (a single-file
      report has none);
    - ``console_errors``: console messages of type ``error`` plus uncaught page errors;
    - ``images``: per ``<img>``: ``src_prefix`` (first 40 characters of ``src``),
      ``naturalWidth``, ``naturalHeight``, ``complete``;
    - ``math_rendered``: ``count`` (typeset math elements known to MathJax), ``containers``
      (MathJax output elements in the DOM), ``errors`` (math error boxes), ``raw_tex``
      (TeX left in visible text outside ``pre``/``code`` and math output: each ``$``,
      ``\\(``, ``\\[`` and control word such as ``\\omega``; a literal ``$`` in prose counts
      too) and ``raw_samples`` (a few such text snippets);
    - ``text``: the body's ``innerText``;
    - ``tables``: each ``<table>`` as a list of rows of cell texts;
    - ``mathjax``: how the wait for MathJax ended (``"done"``, ``"absent"`` or ``"timeout"``);
    - ``timings_s``: seconds spent launching, loading, typesetting and screenshotting.

    Raises RuntimeError if ``/usr/bin/chromium`` is missing.
    """
    _require_chromium()
    from playwright.sync_api import Error as PlaywrightError
    from playwright.sync_api import sync_playwright

    page_path = Path(html_path).resolve()
    if not page_path.is_file():
        raise FileNotFoundError(page_path)
    url = page_path.as_uri()
    shot = Path(screenshot_path)
    shot.parent.mkdir(parents=True, exist_ok=True)

    external: list[str] = []
    local: list[str] = []
    console_errors: list[str] = []
    timings: dict[str, float] = {}
    t0 = time.perf_counter()

    def on_request(request: Any) -> None:
        req_url = request.url
        if req_url.startswith(_LOCAL_SCHEMES):
            if req_url.startswith("file:") and req_url.split("#")[0] != url:
                local.append(req_url)
        elif req_url not in external:
            external.append(req_url)

    def on_route(route: Any) -> None:
        req_url = route.request.url
        if req_url.startswith(_LOCAL_SCHEMES):
            route.continue_()
        else:
            if req_url not in external:
                external.append(req_url)
            route.abort("blockedbyclient")

    def on_websocket(ws: Any) -> None:
        # Not connecting it to the server keeps it in the page; close it right away.
        if ws.url not in external:
            external.append(ws.url)
        ws.close(code=1008, reason="blocked by check_page")

    def on_console(msg: Any) -> None:
        if msg.type == "error":
            console_errors.append(msg.text)

    def on_page_error(exc: Any) -> None:
        console_errors.append(f"pageerror: {exc}")

    with sync_playwright() as pw:
        browser = pw.chromium.launch(executable_path=CHROMIUM, args=CHROMIUM_ARGS, headless=True)
        try:
            context = browser.new_context(
                viewport={"width": viewport[0], "height": viewport[1]},
                service_workers="block",
            )
            context.route("**/*", on_route)
            context.route_web_socket(re.compile(".*"), on_websocket)
            page = context.new_page()
            page.on("request", on_request)
            page.on("console", on_console)
            page.on("pageerror", on_page_error)
            timings["launch"] = time.perf_counter() - t0

            t1 = time.perf_counter()
            page.goto(url, wait_until="load", timeout=timeout_s * 1000)
            timings["load"] = time.perf_counter() - t1

            t1 = time.perf_counter()
            mathjax_state = page.evaluate(_WAIT_FOR_MATHJAX_JS, timeout_s * 1000)
            page.evaluate("() => document.fonts ? document.fonts.ready.then(() => true) : true")
            try:
                page.wait_for_load_state("networkidle", timeout=5000)
            except PlaywrightError:
                pass
            timings["typeset"] = time.perf_counter() - t1

            info = page.evaluate(_COLLECT_JS)

            t1 = time.perf_counter()
            page.screenshot(path=str(shot), full_page=True)
            timings["screenshot"] = time.perf_counter() - t1
            context.close()
        finally:
            browser.close()
    timings["total"] = time.perf_counter() - t0

    return {
        "url": url,
        "external_requests": external,
        "local_requests": local,
        "console_errors": console_errors,
        "images": info["images"],
        "math_rendered": info["math"],
        "text": info["text"],
        "tables": info["tables"],
        "title": info["title"],
        "mathjax": mathjax_state,
        "screenshot": str(shot),
        "timings_s": {k: round(v, 3) for k, v in timings.items()},
    }

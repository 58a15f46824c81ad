"""The HTML report opens offline: no network, code hidden, figures inlined, math typeset.

A small notebook (markdown with inline and display math and a table, a code cell drawing a
matplotlib figure) is executed with a kernel of this interpreter, registered in a temporary
folder, exported with `export_html`, then opened from disk in headless Debian Chromium by
`check_page`. The browser part is skipped when /usr/bin/chromium is absent.
"""

from __future__ import annotations

import base64
import re
import sys
from html.parser import HTMLParser
from pathlib import Path

import pytest

nbformat = pytest.importorskip("nbformat")
nbclient = pytest.importorskip("nbclient")
pytest.importorskip("nbconvert")
pytest.importorskip("matplotlib")
ipykernel_kernelspec = pytest.importorskip("ipykernel.kernelspec")

import browsercheck  # noqa: E402
from browsercheck import check_page  # noqa: E402

from armlib.pipeline.htmlexport import export_html, external_references  # noqa: E402

KERNEL_NAME = "armlib-htmlexport-test"
CODE_MARKER = "SOURCE_CODE_MARKER_91827"

MARKDOWN = r"""# Two-link arm

Joint rates $\omega_1$ and $\omega_2$ follow

$$\dot\omega = M^{-1}(\tau - C\omega - B\omega)$$

and the ensemble mean is $\bar x = \frac{1}{N}\sum_{i=1}^{N} x_i$.

| filter | RMSE $\theta_1$ | time |
|---|---|---|
| EnKF | 0.012 | 1.5 s |
| EnKF-SR | 0.010 | 2.0 s |
"""

CODE = f"""%matplotlib inline
import matplotlib.pyplot as plt
{CODE_MARKER} = [0, 1, 4]
fig, ax = plt.subplots(figsize=(4, 3))
ax.plot([0, 1, 2], {CODE_MARKER}, label="theta")
ax.legend()
plt.show()
"""

needs_chromium = pytest.mark.skipif(
    not Path(browsercheck.CHROMIUM).is_file(),
    reason=f"{browsercheck.CHROMIUM} is missing (apt-get install -y chromium)",
)


class _References(HTMLParser):
    """Every src/href attribute value and every CSS url()/@import target in the page."""

    CSS = re.compile(r"""url\(\s*['"]?([^'")]*)|@import\s+['"]([^'"]*)""", re.IGNORECASE)

    def __init__(self) -> None:
        super().__init__(convert_charrefs=True)
        self.attrs: list[tuple[str, str, str]] = []
        self.css: list[str] = []
        self.imgs: list[str] = []
        self._style = False

    def handle_starttag(self, tag: str, attrs: list[tuple[str, str | None]]) -> None:
        for name, value in attrs:
            if value is None:
                continue
            if name in ("src", "href", "xlink:href", "srcset", "data", "poster"):
                self.attrs.append((tag, name, value))
            if name == "style":
                self.css += [a or b for a, b in self.CSS.findall(value)]
            if tag == "img" and name == "src":
                self.imgs.append(value)
        self._style = tag == "style"

    def handle_endtag(self, tag: str) -> None:
        self._style = False

    def handle_data(self, data: str) -> None:
        if self._style:
            self.css += [a or b for a, b in self.CSS.findall(data)]


@pytest.fixture(scope="module")
def report(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """Execute the notebook with this interpreter's kernel and export it."""
    tmp = tmp_path_factory.mktemp("htmlexport")
    # A kernel spec for sys.executable in a temporary prefix, found first through
    # JUPYTER_PATH; runtime and IPython files stay in tmp too.
    ipykernel_kernelspec.install(kernel_name=KERNEL_NAME, prefix=str(tmp / "prefix"))
    mp = pytest.MonkeyPatch()
    mp.setenv("JUPYTER_PATH", str(tmp / "prefix" / "share" / "jupyter"))
    mp.setenv("JUPYTER_RUNTIME_DIR", str(tmp / "runtime"))
    mp.setenv("IPYTHONDIR", str(tmp / "ipython"))
    try:
        nb = nbformat.v4.new_notebook()
        nb.metadata["kernelspec"] = {"name": KERNEL_NAME, "display_name": KERNEL_NAME}
        nb.cells = [
            nbformat.v4.new_markdown_cell(MARKDOWN),
            nbformat.v4.new_code_cell(CODE),
            nbformat.v4.new_code_cell("import sys; print(sys.executable)"),
        ]
        client = nbclient.NotebookClient(
            nb, kernel_name=KERNEL_NAME, timeout=60, resources={"metadata": {"path": str(tmp)}}
        )
        client.execute()
    finally:
        mp.undo()
    printed = "".join(o.get("text", "") for o in nb.cells[2].outputs)
    assert printed.strip() == sys.executable  # the kernel ran this interpreter
    notebook_path = tmp / "arm.ipynb"
    nbformat.write(nb, notebook_path)

    html_path = tmp / "site" / "arm.html"
    export_html(notebook_path, html_path)
    return html_path


def test_html_references_nothing_on_the_network(report: Path) -> None:
    html = report.read_text(encoding="utf-8")
    refs = _References()
    refs.feed(html)
    remote = re.compile(r"^\s*(https?:)?//", re.IGNORECASE)
    bad_attrs = [(t, n, v[:80]) for t, n, v in refs.attrs if remote.match(v)]
    bad_css = [u[:80] for u in refs.css if remote.match(u)]
    assert bad_attrs == []
    assert bad_css == []
    assert not re.search(r"<script[^>]+src=", html, re.IGNORECASE)
    assert not re.search(r"<link[^>]+href=", html, re.IGNORECASE)
    assert external_references(html) == []
    # No temporary file is left beside the report.
    assert [p.name for p in report.parent.iterdir()] == [report.name]


def test_code_is_hidden_and_outputs_kept(report: Path) -> None:
    html = report.read_text(encoding="utf-8")
    assert CODE_MARKER not in html
    assert "plt.subplots" not in html
    body = html.split("</head>", 1)[1]
    assert "jp-InputArea-editor" not in body and "hl-ipython3" not in body  # no code input
    assert body.count("jp-mod-noInput") == 2  # both code cells, outputs kept
    assert "Two-link arm" in html  # markdown kept
    assert sys.executable in html  # text output kept


def test_figure_is_inlined(report: Path) -> None:
    refs = _References()
    refs.feed(report.read_text(encoding="utf-8"))
    assert len(refs.imgs) == 1
    src = refs.imgs[0]
    assert src.startswith("data:image/png;base64,")
    png = base64.b64decode(src.split(",", 1)[1])
    assert png[:8] == b"\x89PNG\r\n\x1a\n" and len(png) > 1000


def test_mathjax_is_inlined(report: Path) -> None:
    html = report.read_text(encoding="utf-8")
    assert "MathJax.Hub" in html
    assert "STIXMathJax_Main-Regular" in html  # embedded fonts
    assert report.stat().st_size < 4_000_000


@needs_chromium
def test_page_renders_offline_in_chromium(report: Path, tmp_path: Path) -> None:
    shot = tmp_path / "arm.png"
    result = check_page(report, shot)

    assert result["external_requests"] == []
    assert result["local_requests"] == []
    assert result["console_errors"] == []
    assert result["mathjax"] == "done"

    assert len(result["images"]) == 1
    for img in result["images"]:
        assert img["complete"] and img["naturalWidth"] > 0 and img["naturalHeight"] > 0
        assert img["src_prefix"].startswith("data:image/png")

    math = result["math_rendered"]
    assert math["count"] >= 5  # omega_1, omega_2, display, bar x, theta_1
    assert math["containers"] >= math["count"]
    assert math["errors"] == 0
    assert math["raw_tex"] == 0, math["raw_samples"]
    assert "\\dot" not in result["text"] and "\\omega" not in result["text"]

    assert len(result["tables"]) == 1
    table = result["tables"][0]
    assert table[0][0] == "filter" and table[0][1].startswith("RMSE")
    assert [row[0] for row in table[1:]] == ["EnKF", "EnKF-SR"]
    assert table[2][1] == "0.010"
    assert "Two-link arm" in result["text"]

    data = shot.read_bytes()
    assert data[:8] == b"\x89PNG\r\n\x1a\n" and len(data) > 10_000


@needs_chromium
def test_local_font_mode_renders_offline(report: Path, tmp_path: Path) -> None:
    notebook_path = report.parent.parent / "arm.ipynb"
    light = tmp_path / "light.html"
    export_html(notebook_path, light, math="local")
    assert "STIXMathJax_Main-Regular" not in light.read_text(encoding="utf-8")
    result = check_page(light, tmp_path / "light.png")
    assert result["external_requests"] == []
    assert result["local_requests"] == []
    assert result["console_errors"] == []
    assert result["math_rendered"]["count"] >= 5
    assert result["math_rendered"]["raw_tex"] == 0


def test_export_replaces_existing_file(report: Path, tmp_path: Path) -> None:
    notebook_path = report.parent.parent / "arm.ipynb"
    target = tmp_path / "out.html"
    target.write_text("old")
    export_html(notebook_path, target, math="none")
    html = target.read_text(encoding="utf-8")
    assert html.startswith("<!DOCTYPE html>") and "MathJax" not in html
    assert sorted(p.name for p in tmp_path.iterdir()) == ["out.html"]


def test_unknown_math_mode(report: Path, tmp_path: Path) -> None:
    notebook_path = report.parent.parent / "arm.ipynb"
    with pytest.raises(ValueError, match="math must be one of"):
        export_html(notebook_path, tmp_path / "x.html", math="svg")  # type: ignore[arg-type]
    with pytest.raises(FileNotFoundError):
        export_html(tmp_path / "missing.ipynb", tmp_path / "x.html")


def test_missing_chromium_is_a_clear_error(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.setattr(browsercheck, "CHROMIUM", str(tmp_path / "no-chromium"))
    page = tmp_path / "p.html"
    page.write_text("<p>hi</p>")
    with pytest.raises(RuntimeError, match="apt-get install -y chromium"):
        check_page(page, tmp_path / "p.png")

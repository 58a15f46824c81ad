"""Export an executed notebook to one HTML file that opens offline, from any folder.

The page is rendered by nbconvert's ``HTMLExporter`` with the small template in
``armlib/pipeline/templates/offline`` (nbconvert's ``lab`` template without the
require.js and mermaid.js that it loads from CDNs). Code cells are hidden (inputs and
prompts), outputs and markdown are shown, output figures are inlined as base64 ``data:``
URLs (markdown images too, when they lie under the notebook's folder).

Math in markdown (``$...$``, ``$$...$$``, ``\\begin{align}...``) is typeset by MathJax 2.7.9 from
the ``jupyter_server_mathjax`` package, inlined into the page. (nbconvert's markdown renderer
turns an unprotected ``\\(`` into ``(``: write ``$...$``, or ``\\\\(...\\\\)`` in the markdown
source.) Inlined are the core ``MathJax.js``, the combined configuration
``config/TeX-AMS-MML_HTMLorMML-full.js`` and a small in-page "file system" holding every further
file MathJax may load on demand (TeX extensions, the operator dictionary and, with
``math="stix"``, the STIX-Web font metrics and the STIX-Web ``.woff`` fonts as ``data:`` URLs).
MathJax's file loader is redirected to it, so the page makes no request at all; a file that is
not embedded is reported with ``console.error``. The MathJax root is set to the non-fetchable
``mathjax-offline:`` so that nothing can fall back to the network or disk.

``jupyter_server_mathjax`` ships only the HTML-CSS, NativeMML and PreviewHTML output processors
(no CommonHTML, no SVG) and only STIX-Web fonts, hence the two math modes:

- ``"stix"`` (default): MathJax's HTML-CSS output with embedded STIX-Web web fonts; the
  same typesetting in every browser, about 2.1 MB of MathJax in the page;
- ``"local"``: MathJax's PreviewHTML output, which draws math with the reader's own serif fonts
  and CSS, about 0.6 MB of MathJax, coarser (no equation numbers, \\mathbb/\\mathcal only
  as plain letters, accents and braces approximate);
- ``"none"``: no MathJax, TeX stays as text.
"""

from __future__ import annotations

import base64
import functools
import json
import os
import re
import tempfile
import warnings
from html.parser import HTMLParser
from pathlib import Path
from typing import Literal

from armlib.pipeline import paths

TEMPLATE_DIR = paths.TEMPLATES
TEMPLATE_NAME = "offline"

MathMode = Literal["stix", "local", "none"]
MATH_MODES: tuple[str, ...] = ("stix", "local", "none")

#: Files (relative to MathJax's root) that MathJax may load after start-up. All modes.
_COMMON_FILES = (
    "extensions/TeX/**/*.js",  # \color, \cancel, \boldsymbol, \newcommand, mhchem, ...
    "jax/element/mml/optable/*.js",  # operator dictionary, loaded per Unicode block
    "extensions/HelpDialog.js",  # MathJax menu > Help
    "extensions/FontWarnings.js",
)
#: Additionally for the HTML-CSS output with STIX-Web fonts.
_STIX_FILES = (
    "jax/output/HTML-CSS/fonts/STIX-Web/**/*.js",  # font metrics, loaded per font
    "jax/output/HTML-CSS/autoload/*.js",  # menclose, multiline, mglyph, ...
    "extensions/HTML-CSS/*.js",
)
_STIX_WOFF_DIR = "fonts/HTML-CSS/STIX-Web/woff"

_MATHJAX_ROOT = "mathjax-offline:"

# Same TeX settings as nbconvert's default (templates/base/mathjax.html.j2).
_TEX_CONFIG = r"""
  tex2jax: {
    inlineMath: [["$", "$"], ["\\(", "\\)"]],
    displayMath: [["$$", "$$"], ["\\[", "\\]"]],
    processEscapes: true,
    processEnvironments: true
  },
  TeX: {equationNumbers: {autoNumber: "AMS", useLabelIds: true}},
  displayAlign: "center",
  messageStyle: "none",
  // The context menu must not offer what is not embedded (other renderers, translations).
  MathMenu: {showRenderer: false, showLocale: false},"""

_OUTPUT_CONFIG = {
    # HTML-CSS with the embedded STIX-Web fonts; never look for locally installed fonts
    # (MathJax would then want metrics files that are not embedded) nor for image fonts.
    "stix": """
  jax: ["input/TeX", "output/HTML-CSS"],
  "HTML-CSS": {
    availableFonts: [], preferredFont: null, webFont: "STIX-Web", imageFont: null,
    linebreaks: {automatic: true}
  },""",
    # PreviewHTML draws with local fonts. The combined config still registers HTML-CSS (for
    # the menu): give it no fonts to load ("generic" Unicode fonts) and select PreviewHTML.
    "local": """
  jax: ["input/TeX", "output/PreviewHTML"],
  menuSettings: {renderer: "PreviewHTML"},
  "HTML-CSS": {availableFonts: [], preferredFont: null, webFont: null, imageFont: null},""",
}

# Redirects MathJax's script loader to the embedded files and its @font-face rules to the
# embedded fonts. FILES maps "[MathJax]/path.js" to source text, FONTS a font name to base64.
_SHIM_JS = r"""
(function (FILES, FONTS) {
  var AJAX = MathJax.Ajax, loadJS = AJAX.loader.JS, styleString = AJAX.StyleString;
  var has = function (obj, key) { return Object.prototype.hasOwnProperty.call(obj, key); };
  AJAX.loader.JS = function (file, callback) {
    var name = this.fileName(file);
    if (!has(FILES, name)) {
      if (window.console) { console.error("MathJax: " + name + " is not embedded in this page"); }
      return loadJS.call(this, file, callback);
    }
    var script = document.createElement("script");
    this.loading[file] = {
      callback: callback, status: this.STATUS.OK, script: script,
      timeout: setTimeout(MathJax.Callback(["loadTimeout", this, file]), this.timeout)
    };
    this.loading[file].message = MathJax.Message.File(name);  // loadComplete clears it
    script.type = "text/javascript";
    script.text = FILES[name];  // runs now and calls MathJax.Ajax.loadComplete(file)
    this.head.appendChild(script);
  };
  // url('.../NAME.woff?V=2.7.9') format('woff'), url('.../NAME.otf') format('opentype')
  var ONE_URL = "url\\('[^']*'\\)(?:\\s*format\\('[a-z]+'\\))?";
  var FONT_URL = new RegExp("url\\('[^']*/([A-Za-z0-9_-]+)\\.(?:woff|otf|eot|svg)[^']*'\\)" +
    "(?:\\s*format\\('[a-z]+'\\))?(?:\\s*,\\s*" + ONE_URL + ")*", "g");
  AJAX.StyleString = function (styles) {
    // A font that is not embedded (e.g. the MathJax TeX fonts named in NativeMML's and the
    // assistive MathML's styles) becomes local(): used if installed, never fetched.
    return styleString.call(this, styles).replace(FONT_URL, function (all, font) {
      if (!has(FONTS, font)) { return "local('" + font + "')"; }
      return "url(data:font/woff;base64," + FONTS[font] + ") format('woff')";
    // HTML-CSS's "MathJax_Blank" font is meant not to load: from file:// its about:blank
    // source is a CORS error in the console, a missing local font is not.
    }).replace(/url\('about:blank'\)/g, "local('MathJax_Blank')");
  };
})(%(files)s, %(fonts)s);
"""


def _mathjax_static_dir() -> Path:
    try:
        import jupyter_server_mathjax
    except ImportError as exc:  # pragma: no cover - it is a declared dependency
        raise RuntimeError(
            "jupyter-server-mathjax is needed for offline math: pip install jupyter-server-mathjax"
        ) from exc
    static = Path(jupyter_server_mathjax.__file__).resolve().parent / "static"
    if not (static / "MathJax.js").is_file():
        raise RuntimeError(f"MathJax.js not found in {static}")
    return static


def _script_safe(js: str) -> str:
    """Make JavaScript source safe to place inside an HTML <script> element."""
    return (
        js.replace("</script", "<\\/script")
        .replace("</SCRIPT", "<\\/SCRIPT")
        .replace("<!--", "<\\!--")
    )


def _js_literal(obj: object) -> str:
    """JSON as a JavaScript literal that cannot end or confuse the enclosing <script>."""
    return (
        json.dumps(obj, ensure_ascii=True, separators=(",", ":"), sort_keys=True)
        .replace("<", "\\u003c")
        .replace(">", "\\u003e")
    )


@functools.lru_cache(maxsize=4)
def _mathjax_payload(math: str) -> dict[str, str] | None:
    """The config script and library script that the offline template inlines."""
    if math == "none":
        return None
    static = _mathjax_static_dir()
    core = (static / "MathJax.js").read_text(encoding="utf-8")
    combined = (static / "config" / "TeX-AMS-MML_HTMLorMML-full.js").read_text(encoding="utf-8")

    patterns = _COMMON_FILES + (_STIX_FILES if math == "stix" else ())
    files: dict[str, str] = {}
    for pattern in patterns:
        for path in sorted(static.glob(pattern)):
            rel = path.relative_to(static).as_posix()
            files[f"[MathJax]/{rel}"] = path.read_text(encoding="utf-8")
    fonts: dict[str, str] = {}
    if math == "stix":
        for path in sorted((static / _STIX_WOFF_DIR).glob("*.woff")):
            fonts[path.stem] = base64.b64encode(path.read_bytes()).decode("ascii")
        if not fonts:
            raise RuntimeError(f"no STIX-Web fonts under {static / _STIX_WOFF_DIR}")

    library = "\n".join(
        [
            core,
            # Set before the combined config registers its preloaded files under the root.
            f"MathJax.Ajax.config.root = {json.dumps(_MATHJAX_ROOT)};",
            combined,
            _SHIM_JS % {"files": _js_literal(files), "fonts": _js_literal(fonts)},
        ]
    )
    config = "\n".join(
        [
            "window.MathJax = {",
            f"  root: {json.dumps(_MATHJAX_ROOT)},",
            _TEX_CONFIG,
            _OUTPUT_CONFIG[math],
            "};",
        ]
    )
    found = re.search(r'MathJax\.version\s*=\s*"([^"]+)"', core)
    version = found.group(1) if found else "2"
    return {"config": _script_safe(config), "library": _script_safe(library), "version": version}


_EXTERNAL_URL = re.compile(r"^\s*(?:https?:)?//", re.IGNORECASE)
_CSS_URL = re.compile(
    r"""url\(\s*(['"]?)([^'")]*)\1\s*\)|@import\s+(['"])([^'"]*)\3""", re.IGNORECASE
)


class _ReferenceCollector(HTMLParser):
    """Collects the URLs a browser fetches by itself (not <a href> links)."""

    def __init__(self) -> None:
        super().__init__(convert_charrefs=True)
        self.refs: list[str] = []
        self._in_style = False

    def _add(self, where: str, url: str) -> None:
        if _EXTERNAL_URL.match(url):
            self.refs.append(f"{where}: {url.strip()}")

    def _css(self, where: str, css: str) -> None:
        for m in _CSS_URL.finditer(css):
            self._add(where, m.group(2) if m.group(2) is not None else m.group(4))

    def handle_starttag(self, tag: str, attrs: list[tuple[str, str | None]]) -> None:
        for name, value in attrs:
            if value is None:
                continue
            if name in ("src", "poster", "background") or (name == "data" and tag == "object"):
                self._add(f"<{tag} {name}>", value)
            elif name in ("srcset", "imagesrcset"):
                for candidate in value.split(","):
                    self._add(f"<{tag} {name}>", candidate.strip().split(" ")[0])
            elif name in ("href", "xlink:href") and tag in ("link", "image", "use", "base"):
                self._add(f"<{tag} {name}>", value)
            elif name == "style":
                self._css(f"<{tag} style>", value)
        if tag == "style":
            self._in_style = True

    def handle_endtag(self, tag: str) -> None:
        if tag == "style":
            self._in_style = False

    def handle_data(self, data: str) -> None:
        if self._in_style:
            self._css("<style>", data)


def external_references(html: str) -> list[str]:
    """Return the http(s) or protocol-relative URLs that ``html`` makes a browser fetch.

    Looks at ``src``/``srcset``/``poster`` attributes, ``<link href>``, SVG ``<image>`` and
    ``<use>`` references, ``<object data>`` and CSS ``url()``/``@import`` in ``<style>``
    elements and ``style`` attributes. Plain links (``<a href>``) and text inside scripts are
    not references. Each item reads ``"<tag attribute>: URL"``.
    """
    collector = _ReferenceCollector()
    collector.feed(html)
    collector.close()
    return collector.refs


def export_html(
    notebook_path: str | os.PathLike[str],
    html_path: str | os.PathLike[str],
    *,
    math: MathMode = "stix",
) -> None:
    """Convert an executed notebook to a single self-contained HTML file.

    Code cells are hidden (no inputs, no prompts); outputs and markdown are kept. Figures are
    inlined as base64, and the page neither loads nor links anything from the network: no
    require.js, no mermaid.js, and MathJax with everything it needs is inlined (see the module
    docstring for ``math``: ``"stix"``, ``"local"`` or ``"none"``). The file is rendered to a
    temporary file in the destination folder and moved onto ``html_path`` with ``os.replace``,
    so readers never see a partial page.

    Raises FileNotFoundError if the notebook does not exist and ValueError for an unknown
    ``math`` mode.
    """
    from nbconvert import HTMLExporter

    if math not in MATH_MODES:
        raise ValueError(f"math must be one of {MATH_MODES}, not {math!r}")
    notebook = Path(notebook_path)
    if not notebook.is_file():
        raise FileNotFoundError(notebook)
    target = Path(html_path)

    exporter = HTMLExporter(
        template_name=TEMPLATE_NAME,
        extra_template_basedirs=[str(TEMPLATE_DIR)],
        exclude_input=True,
        exclude_input_prompt=True,
        exclude_output_prompt=True,
        embed_images=True,  # markdown images under the notebook's folder become data: URLs
    )
    resources = {"offline_mathjax": _mathjax_payload(math)}
    body, _ = exporter.from_filename(str(notebook), resources=resources)
    refs = external_references(body)
    if refs:  # e.g. a markdown image or an HTML output that points at the web
        warnings.warn(
            f"{target.name} will not be self-contained, it fetches: " + "; ".join(refs[:5]),
            stacklevel=2,
        )

    target.parent.mkdir(parents=True, exist_ok=True)
    fd, tmp_name = tempfile.mkstemp(dir=target.parent, prefix=f".{target.name}.", suffix=".tmp")
    try:
        with os.fdopen(fd, "w", encoding="utf-8", newline="\n") as tmp:
            tmp.write(body)
            tmp.flush()
            os.fsync(tmp.fileno())
        mode = target.stat().st_mode & 0o777 if target.exists() else 0o644
        os.chmod(tmp_name, mode)
        os.replace(tmp_name, target)
    except BaseException:
        try:
            os.unlink(tmp_name)
        except FileNotFoundError:
            pass
        raise

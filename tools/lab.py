"""``make lab``: Jupyter Lab on a scratch copy of the notebooks, on this machine only.

The notebook sources in ``notebooks/`` are what ``make report`` executes; exploring must not
change them. So Lab opens ``reports/explore/notebooks/``, a copy made on first use (an existing
copy, with the user's edits, is kept; delete it to start again from the sources). Lab serves on
127.0.0.1 without opening a browser (a container usually has none), accepts root (containers
run as root), uses the project's kernel by default, and opens the percent-format ``.py``
sources as notebooks through jupytext. Jupyter prints the URL with its token.
"""

import os
import shutil
import sys
from pathlib import Path

from armlib.pipeline.paths import EXPLORE, NOTEBOOKS, ROOT

SCRATCH = EXPLORE / "notebooks"


def main() -> int:
    SCRATCH.mkdir(parents=True, exist_ok=True)
    for source in sorted(NOTEBOOKS.glob("*.py")):
        if not (SCRATCH / source.name).exists():
            shutil.copy2(source, SCRATCH / source.name)
    print(f"[lab] serving {SCRATCH.relative_to(ROOT)} (copies of notebooks/; the sources are "
          "never touched), kernel 'Python (armlib)'")
    port = os.environ.get("PORT", "8888")
    argv = [str(Path(sys.executable).parent / "jupyter"), "lab", f"--notebook-dir={SCRATCH}",
            "--ServerApp.ip=127.0.0.1", f"--ServerApp.port={port}", "--no-browser",
            "--MappingKernelManager.default_kernel_name=armlib"]
    if os.geteuid() == 0:
        argv.append("--allow-root")
    os.execv(argv[0], argv)


if __name__ == "__main__":
    sys.exit(main())

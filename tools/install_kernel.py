"""Register the project's Jupyter kernel "armlib" inside .venv (used by papermill and `make lab`).

The kernel's own log is set to CRITICAL: ipykernel warns about TCP transport on every start and
logs an interrupt at every shutdown, which would bury the pipeline's progress lines. Errors in a
notebook are unaffected: papermill records them in the output notebook.
"""

import json
import sys
from pathlib import Path

from ipykernel.kernelspec import install

path = Path(install(kernel_name="armlib", display_name="Python (armlib)", prefix=sys.prefix))
spec = json.loads((path / "kernel.json").read_text())
if "--IPKernelApp.log_level=CRITICAL" not in spec["argv"]:
    spec["argv"].append("--IPKernelApp.log_level=CRITICAL")
(path / "kernel.json").write_text(json.dumps(spec, indent=1) + "\n")
print(f"kernel armlib: {path}")

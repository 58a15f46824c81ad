"""Where the application's files are: the checkout and its folders, named once.

armlib is installed editable from the checkout (``make env``), so the checkout is the folder
above the ``armlib`` package. Every other module takes its paths from here instead of counting
``parents[N]`` of its own file.
"""

from __future__ import annotations

from pathlib import Path

__all__ = ["ENVIRONMENT_LOCK", "EXPLORE", "FAILED", "NOTEBOOKS", "PACKAGE", "PARAMS", "REPORTS",
           "ROOT", "TEMPLATES"]

#: The armlib package folder (the checkout's, for an editable install).
PACKAGE = Path(__file__).resolve().parents[1]
#: The checkout: params/, notebooks/, reports/, environment.lock.
ROOT = PACKAGE.parent
#: The YAML parameters ``make report`` runs.
PARAMS = ROOT / "params"
#: The jupytext notebooks the pipeline executes.
NOTEBOOKS = ROOT / "notebooks"
#: The reports folder (``make report``'s default --out).
REPORTS = ROOT / "reports"
#: Where notebooks run by hand (``make lab``) write their outputs.
EXPLORE = REPORTS / "explore"
#: Under a reports folder: the output notebooks of failed executions, one folder per execution.
FAILED = "failed"
#: The HTML exporter's nbconvert templates.
TEMPLATES = PACKAGE / "pipeline" / "templates"
#: Every package of the environment, pinned with its hashes.
ENVIRONMENT_LOCK = ROOT / "environment.lock"

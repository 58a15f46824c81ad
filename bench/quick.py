"""The quick parameters: a copy of ``params/`` on which the whole pipeline runs in seconds.

``make bench``'s pipeline sections (``bench.py --quick``, ``cluster.py``) run on it, and the tests
use it (``tests/helpers.py``'s ``tiny_params``). It lives with the benchmark, which needs it at
run time, rather than in the library (which ships no test settings) or in the tests (which
nothing else imports).
"""

from __future__ import annotations

import shutil
from pathlib import Path

import yaml

__all__ = ["write_quick_copy"]

#: runs.yaml: (section, key, value) of the quick copy.
RUNS = (("table1", "ensemble_sizes", [20, 30]),
        ("monte_carlo", "seeds", 5),
        ("monte_carlo", "timing_repeats", 2),
        ("monte_carlo", "timing_best_of", 1),
        ("sweep", "ensemble_sizes", [20, 30]),
        ("sweep", "seeds", 3),
        ("sweep", "timing_repeats", 2))
#: study.yaml: (section, key, value) of the quick copy.
STUDY = (("study", "ensemble_sizes", [20, 30]),
         ("study", "seeds", 5),
         ("study", "burn_in", 0.2),
         ("study", "r_sd", [0.002, 0.01]),
         ("study", "q_sd", [0.0003, 0.003]),
         ("study", "guess_omega_sd", [1.0]),
         ("study", "dt", [0.01]),
         ("study", "omega0_1", [1.0]),
         ("study", "omega0_2", [-1.0]),
         ("study", "theta0_1", [0.7853981633974483]),
         ("study", "theta0_2", [1.5707963267948966]),
         ("calibration", "ensemble_size", 20),
         ("calibration", "seeds", 5),
         ("calibration", "max_evaluations", 6),
         ("references", "ensemble_size", 20),
         ("references", "seeds", 5),
         ("references", "pf_particles", [30, 100]),
         ("references", "pf_seeds", 3),
         ("dof", "links", [3]),
         ("dof", "ensemble_sizes", [5, 20]),
         ("dof", "seeds", [4, 3]),
         ("dof", "tuning_seeds", [1, 1]),
         ("dof", "inflation", [1.0, 1.1]),
         ("dof", "burn_in", 0.2),
         ("closed_loop", "ensemble_sizes", [20, 30]),
         ("closed_loop", "seeds", 3),
         ("closed_loop", "duration", 1.0),
         ("closed_loop", "kd_iterations", 2),
         ("closed_loop", "kd_seeds", 2),
         ("closed_loop", "kd_duration", 0.5))


def write_quick_copy(source: str | Path, folder: str | Path) -> Path:
    """Copy the params folder ``source`` to ``folder`` (which must not exist) with a few dozen
    members (20 and 30) and a handful of seeds, a 2 x 2 study, a short calibration and a
    1 s closed loop on 3 seeds: the whole pipeline in seconds. Returns ``folder``."""
    folder = Path(folder)
    shutil.copytree(source, folder)
    for name, edits in (("runs.yaml", RUNS), ("study.yaml", STUDY)):
        data = yaml.safe_load((folder / name).read_text())
        for section, key, value in edits:
            data[section][key]["value"] = value
        (folder / name).write_text(yaml.safe_dump(data, sort_keys=False))
    return folder

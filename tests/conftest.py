import fcntl
import json
import shutil
import subprocess
from pathlib import Path

import pytest
from helpers import pipeline, tiny_params
from hypothesis import settings

from armlib.arm import Arm
from armlib.pipeline import params

ROOT = Path(__file__).resolve().parents[1]

# The property tests draw the same examples on every run and every Python (a failure is
# reproduced by running the suite again, not by luck); no example database is written.
settings.register_profile("armlib", derandomize=True, database=None)
settings.load_profile("armlib")


@pytest.fixture(scope="session")
def setup() -> params.Setup:
    return params.load(ROOT / "params")


@pytest.fixture(scope="session")
def arm() -> Arm:
    return Arm(m1=1.4, m2=1.0, L1=0.30, L2=0.33, Lg1=0.11, Lg2=0.16, I1=0.00806, I2=0.0194)


@pytest.fixture(scope="session")
def built(tmp_path_factory: pytest.TempPathFactory, worker_id: str):
    """The real pipeline on tiny settings, once per test run: (params, reports, process).

    Shared by the xdist workers of ``make test``: the first to need it builds it (under a file
    lock) while the other waits, then both read the same folder. Read only: a test that changes
    or damages a build works on a copy (``helpers.copy_build``)."""
    root = tmp_path_factory.getbasetemp()
    if worker_id != "master":  # the workers' base folders lie side by side in the run's
        root = root.parent
    base, record = root / "pipeline", root / "pipeline.json"
    with open(root / "pipeline.lock", "w") as lock:
        fcntl.flock(lock, fcntl.LOCK_EX)
        if not record.exists():
            shutil.rmtree(base, ignore_errors=True)
            base.mkdir()
            proc = pipeline(tiny_params(base / "params"), base / "reports")
            record.write_text(json.dumps([proc.args, proc.returncode, proc.stdout,
                                          proc.stderr]))
    args, returncode, stdout, stderr = json.loads(record.read_text())
    return (base / "params", base / "reports",
            subprocess.CompletedProcess(args, returncode, stdout, stderr))


#: The integration modules that take longest (about a minute or more each on this machine),
#: longest first.
LONGEST = ("test_dask", "test_deadline", "test_faults", "test_viewer", "test_browser",
           "test_explore", "test_hardening")


def _rank(scope: str) -> tuple[int, int]:
    """The order the xdist work units are handed out in: the session's build first (the first
    test of test_pipeline builds it), then the unit tests (the other worker runs them while it
    is built), then the longest modules, then the rest."""
    if scope == "test_pipeline":
        return (0, 0)
    if scope.startswith("tests/unit/"):
        return (1, 0)
    if scope in LONGEST:
        return (2, LONGEST.index(scope))
    return (3, 0)


@pytest.hookimpl(tryfirst=True)
def pytest_xdist_make_scheduler(config: pytest.Config, log):
    """``--dist loadgroup`` with its work units in ``_rank`` order (xdist's own hands out the
    groups with the most tests first, whatever they cost)."""
    if config.getvalue("dist") != "loadgroup":
        return None
    from xdist.scheduler import LoadGroupScheduling

    class Ranked(LoadGroupScheduling):
        def _assign_work_unit(self, node) -> None:
            # xdist takes the queue's first unit (the queue is an OrderedDict)
            self.workqueue.move_to_end(min(self.workqueue, key=_rank), last=False)
            super()._assign_work_unit(node)

    return Ranked(config, log)


@pytest.hookimpl(tryfirst=True)  # before xdist's own hook reads the groups
def pytest_collection_modifyitems(config: pytest.Config, items: list[pytest.Item]) -> None:
    """The xdist groups of ``pytest -n 2 --dist loadgroup`` (make test): each integration
    module stays on one worker (its module-scoped fixtures made once, its tests in their
    order); the modules and the unit tests go wherever a worker is free, in ``_rank``'s order.
    The session's build (``built``) is shared by both workers."""
    for item in items:
        if item.path.parent.name == "integration":
            item.add_marker(pytest.mark.xdist_group(item.path.stem))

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
def built(tmp_path_factory):
    """The real pipeline on tiny settings, once per session: (params, reports, process)."""
    base = tmp_path_factory.mktemp("pipeline")
    params_dir = tiny_params(base / "params")
    out = base / "reports"
    proc = pipeline(params_dir, out)
    return params_dir, out, proc


@pytest.hookimpl(tryfirst=True)  # before xdist's own hook reads the groups
def pytest_collection_modifyitems(config: pytest.Config, items: list[pytest.Item]) -> None:
    """The xdist groups of `pytest -n 2 --dist loadgroup` (make test). Every test of the
    session's build runs on one worker: the build is made once and its tests run one after the
    other (each pipeline they start runs 2 executions side by side already), while the other
    worker takes the rest. Each other integration module stays on one worker too (its
    module-scoped fixture made once, its tests in their order); the unit tests go wherever a
    worker is free."""
    for item in items:
        if "built" in getattr(item, "fixturenames", ()):
            item.add_marker(pytest.mark.xdist_group("build"))
        elif item.path.parent.name == "integration":
            item.add_marker(pytest.mark.xdist_group(item.path.stem))

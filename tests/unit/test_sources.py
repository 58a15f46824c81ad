"""The inputs hash of an execution covers the code it runs and the environment under it, and
nothing else: a library edit reruns the runs; an edit of the HTML exporter or of the report's
tables reruns only the report; a changed environment.lock reruns everything; a README edit
nothing."""

import hashlib
import shutil
from pathlib import Path

import pytest

from armlib.pipeline import paths, sources

ROOT = Path(__file__).resolve().parents[2]
NOTEBOOKS = ROOT / "notebooks"
REPORT_MODULES = ("armlib.pipeline.htmlexport",)  # what the driver runs for the report


@pytest.fixture
def package(tmp_path):
    """A copy of the checkout's package, with its environment.lock and README beside it."""
    for name in ("environment.lock", "README.md"):
        shutil.copy2(ROOT / name, tmp_path / name)
    return Path(shutil.copytree(ROOT / "armlib", tmp_path / "armlib",
                                ignore=shutil.ignore_patterns("__pycache__")))


def _hashes(package):
    lock = package.parent / "environment.lock"
    run = sources.code_hash((NOTEBOOKS / "estimate.py").read_text(), package=package, lock=lock)
    mc = sources.code_hash((NOTEBOOKS / "montecarlo.py").read_text(), package=package,
                           lock=lock)
    report = sources.code_hash((NOTEBOOKS / "report.py").read_text(), modules=REPORT_MODULES,
                               data=[package / "pipeline" / "templates"], package=package,
                               lock=lock)
    return run, mc, report


def _edit(path: Path) -> None:
    path.write_text(path.read_text() + "\n# an edit\n")


@pytest.mark.slow
def test_the_copy_hashes_like_the_checkout(package):
    assert _hashes(package) == _hashes(paths.PACKAGE)


@pytest.mark.slow
@pytest.mark.parametrize("edited", ["filters.py", "analysis.py", "compiled/stepper.py"])
def test_a_filter_edit_reruns_the_runs_and_the_report(package, edited):
    # armlib.compiled is imported inside a function (backends.compiled): it counts
    before = _hashes(package)
    _edit(package / edited)
    after = _hashes(package)
    assert all(a != b for a, b in zip(after, before, strict=True))


@pytest.mark.slow
@pytest.mark.parametrize("edited", ["pipeline/htmlexport.py", "pipeline/tables.py",
                                    "pipeline/templates/offline/index.html.j2"])
def test_a_report_edit_reruns_only_the_report(package, edited):
    run, mc, report = _hashes(package)
    target = package / edited
    assert target.exists(), edited
    _edit(target)
    assert _hashes(package)[:2] == (run, mc)
    assert _hashes(package)[2] != report


def test_a_recording_edit_reruns_the_single_runs_only(package):
    run, mc, report = _hashes(package)
    _edit(package / "pipeline" / "recording.py")
    new_run, new_mc, _ = _hashes(package)
    assert new_run != run and new_mc == mc


def test_a_changed_environment_lock_reruns_everything(package):
    before = _hashes(package)
    lock = package.parent / "environment.lock"
    lock.write_text(lock.read_text().replace("numpy==", "numpy===", 1))
    after = _hashes(package)
    assert all(a != b for a, b in zip(after, before, strict=True))


def test_a_readme_edit_reruns_nothing(package):
    before = _hashes(package)
    _edit(package.parent / "README.md")
    assert _hashes(package) == before


def test_the_default_lock_is_the_checkouts(monkeypatch, tmp_path):
    text = (NOTEBOOKS / "estimate.py").read_text()
    assert paths.ENVIRONMENT_LOCK == ROOT / "environment.lock"
    assert sources.code_hash(text) == sources.code_hash(text, lock=ROOT / "environment.lock")
    assert sources.environment_hash() == hashlib.sha256(
        (ROOT / "environment.lock").read_bytes()).hexdigest()
    other = tmp_path / "environment.lock"
    other.write_text("numpy==0\n")
    monkeypatch.setattr(paths, "ENVIRONMENT_LOCK", other)
    assert sources.environment_hash() == hashlib.sha256(b"numpy==0\n").hexdigest()


def test_a_missing_lock_is_one_line_naming_it(tmp_path):
    with pytest.raises(OSError) as err:
        sources.environment_hash(tmp_path / "environment.lock")
    message = str(err.value)
    assert "\n" not in message and str(tmp_path / "environment.lock") in message
    assert "cannot read the environment lock" in message


def test_imports_inside_functions_count():
    found = sources.imported_modules("def f():\n    from armlib.pipeline import recording\n")
    assert found == {"armlib.pipeline", "armlib.pipeline.recording"}
    assert sources.imported_modules("from armlib.arm import Arm\nimport numpy\n") == {
        "armlib.arm"}

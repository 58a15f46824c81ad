"""The report in a real browser: headless Debian Chromium opens reports/report.html from disk."""

import os
from pathlib import Path

import browsercheck
import pytest

ROOT = Path(__file__).resolve().parents[2]
REQUIRED = os.environ.get("ARMLIB_REQUIRE_BROWSER") == "1"  # set by .ci/run


@pytest.fixture(scope="module")
def page(built):
    if not Path("/usr/bin/chromium").exists():
        if REQUIRED:
            pytest.fail("ARMLIB_REQUIRE_BROWSER=1 but /usr/bin/chromium is missing")
        pytest.skip("Debian's chromium is not installed (apt-get install chromium)")
    _, out, _ = built
    shot = ROOT / "reports" / "browser-check.png"
    shot.parent.mkdir(exist_ok=True)
    return browsercheck.check_page(out / "report.html", shot)


def test_no_request_leaves_the_machine(page):
    assert page["external_requests"] == []
    assert page["local_requests"] == []  # not even a file next to it: one self-contained page


def test_no_console_error(page):
    assert page["console_errors"] == []


def test_every_image_decoded(page):
    assert len(page["images"]) >= 7
    for img in page["images"]:
        assert img["complete"] and img["naturalWidth"] > 100 and img["naturalHeight"] > 100


def test_table1_rows_present(page):
    tables = [t for t in page["tables"] if t and "RMSE ω1 shoulder (rad/s)" in str(t)]
    assert len(tables) >= 2  # Monte Carlo and single-run tables, per scenario
    header = tables[0][0]
    for cell in ("EnKF, N = 20", "EnKF-SR, N = 20", "EnKF, N = 30", "EnKF-SR, N = 30"):
        assert cell in header
    labels = [row[0] for row in tables[0][1:]]
    assert labels[:6] == ["RMSE ω1 shoulder (rad/s)", "RMSE ω2 elbow (rad/s)",
                          "RMSE ω1 after the burn-in (rad/s)", "RMSE ω2 after the burn-in (rad/s)",
                          "median filter time (CPU s)", "accuracy ω1, ω2 (%; the paper: > 96)"]
    # the reference estimators' columns, and each filter's RMSE over the particle filter's
    for cell in ("EKF", "UKF", "particles"):
        assert any(cell in h for h in header), header
    assert labels[6:] == ["RMSE ω1, ω2 / the PF's (all steps; after the burn-in)"]


def test_math_rendered(page):
    math = page["math_rendered"]
    assert math["count"] >= 20 and math["errors"] == 0 and math["raw_tex"] == 0
    assert page["mathjax"] == "done"


def test_screenshot_saved(page):
    shot = Path(page["screenshot"])
    assert shot.stat().st_size > 50_000
    assert shot.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"

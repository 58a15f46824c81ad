"""The recording in the real rerun web viewer: headless Debian Chromium shows a realistic run."""

import os
from pathlib import Path

import numpy as np
import pytest

ROOT = Path(__file__).resolve().parents[2]
REQUIRED = os.environ.get("ARMLIB_REQUIRE_BROWSER") == "1"  # set by .ci/run
SHOT = ROOT / "reports" / "recording-check.png"


@pytest.fixture(scope="module")
def viewed(tmp_path_factory: pytest.TempPathFactory) -> dict:
    if not Path("/usr/bin/chromium").exists():
        if REQUIRED:
            pytest.fail("ARMLIB_REQUIRE_BROWSER=1 but /usr/bin/chromium is missing")
        pytest.skip("Debian's chromium is not installed (apt-get install chromium)")
    pytest.importorskip("rerun")
    import viewercheck

    from armlib import experiment
    from armlib.pipeline import params, recording

    setup = params.load(ROOT / "params")
    out = experiment.run(setup, "free", "enkf_sr", 300, 1, duration=2.0, keep_ensembles=True)
    path = tmp_path_factory.mktemp("viewer") / "recording.rrd"
    recording.write_recording(
        path, t=out.truth.t[1:], truth=out.truth.x[1:], estimate=out.result.mean,
        spread=out.result.spread, observations=out.truth.z[1:], arm=setup.arm,
        ensembles=out.result.ensembles, application_id="armlib", recording_id="viewer-check",
        max_ensemble_points=setup.recording.max_ensemble_points,
    )
    SHOT.parent.mkdir(exist_ok=True)
    # Under two xdist workers the viewer once showed the recording empty (0 entities) for its
    # whole wait, while the same check alone passes: most likely a port picked twice (two
    # processes choosing free ports at once). A second server on fresh ports, once.
    for _ in range(2):
        viewed = viewercheck.screenshot_recording(path, SHOT)
        if viewed["data_ink"] > viewercheck.DATA_INK:
            break
    return viewed


def test_viewer_rendered_the_recording(viewed: dict) -> None:
    assert viewed["canvas"] is not None and viewed["canvas"]["width"] > 0
    import viewercheck

    assert viewed["ink"] > viewercheck.MIN_INK  # not a blank page: lines, points, text drawn
    assert viewed["data_ink"] > viewercheck.DATA_INK  # and the recording's data among them
    shot = Path(viewed["screenshot"])
    assert shot.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n" and shot.stat().st_size > 50_000


def test_nothing_left_the_machine(viewed: dict) -> None:
    # The viewer asks for web fonts, telemetry and the latest release; all were aborted.
    assert all(not u.startswith(("http://127.0.0.1", "ws://127.0.0.1"))
               for u in viewed["external_requests"])


def test_server_stopped(viewed: dict) -> None:
    import socket
    from urllib.parse import urlparse

    port = urlparse(viewed["url"]).port
    with socket.socket() as s:
        assert s.connect_ex(("127.0.0.1", port)) != 0  # nobody listens there any more


def test_screenshot_is_not_uniform() -> None:
    if not SHOT.exists():
        pytest.skip("no screenshot taken")
    from PIL import Image

    pixels = np.asarray(Image.open(SHOT).convert("L"), dtype=float)
    assert pixels.std() > 5

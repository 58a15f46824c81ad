"""The explorer: ``armlib.pipeline.explorer`` gives ``experiment.run``'s numbers for both
methods on one seed; bad controls show params/'s one-line messages and keep the last good
figure; ``notebooks/explore.py`` runs under nbclient (widget state stored) and answers a
change of its widgets once per burst of changes; ``make explore`` serves it to a browser."""

import dataclasses
import io
import json
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import jupytext
import nbformat
import numpy as np
import psutil
import pytest
from helpers import ROOT, free_port, listening
from nbclient import NotebookClient
from PIL import Image

from armlib import experiment
from armlib.pipeline import artifacts, explorer, params, results

REQUIRED = os.environ.get("ARMLIB_REQUIRE_BROWSER") == "1"  # set by .ci/run
SHOT = ROOT / "reports" / "explorer-check.png"
FONT_AWESOME = "https://cdn.jsdelivr.net/npm/@fortawesome/fontawesome-free@"


@pytest.fixture(scope="module")
def setup():
    return params.load()


def _short(setup, **change):
    """The default controls over 2 s at another set-up (dt divides scenario.yaml's 10 s)."""
    return dataclasses.replace(explorer.defaults(setup), **{
        "duration": 2.0, "dt": 0.02, "r_sd": 0.01, "q_sd": 0.002, "guess_omega_sd": 0.5,
        "ensemble_size": 100, "seed": 5} | change)


def _direct(setup, c, method):
    """``experiment.run`` at controls ``c``, set up by hand (params.variant)."""
    vs = params.variant(setup, r_sd=c.r_sd, q_sd=c.q_sd, guess_omega_sd=c.guess_omega_sd,
                        dt=c.dt)
    return experiment.run(vs, c.scenario, method, c.ensemble_size, c.seed, duration=c.duration,
                          burn_in_steps=round(setup.study_grid.burn_in / c.dt))


@pytest.fixture(scope="module")
def good(setup):
    """A view after one good update (bad ones leave it as it is)."""
    view = explorer.View(setup)
    assert view.update(_short(setup))
    return view


def _lines(fig):
    """The figure's line data: per axes, the y data of each line."""
    return [[np.asarray(line.get_ydata()) for line in ax.lines] for ax in fig.axes]


def test_an_update_is_experiment_run_of_both_methods_on_one_seed(setup):
    view = explorer.View(setup)
    c = _short(setup, scenario="reach", method_a="enkf_sr", method_b="enkf")
    assert view.update(c) and view.message == ""
    a, b = (_direct(setup, c, m) for m in (c.method_a, c.method_b))
    np.testing.assert_array_equal(a.truth.x, b.truth.x)  # common random numbers
    lines = _lines(view.fig)
    for col, i in enumerate((2, 3)):  # omega1, omega2: truth, A, B above; errors below
        top, low = lines[col], lines[2 + col]
        np.testing.assert_array_equal(top[0], a.truth.x[1:, i])
        np.testing.assert_array_equal(top[1], a.result.mean[:, i])
        np.testing.assert_array_equal(top[2], b.result.mean[:, i])
        np.testing.assert_array_equal(low[0], a.result.mean[:, i] - a.truth.x[1:, i])
        np.testing.assert_array_equal(low[1], b.result.mean[:, i] - b.truth.x[1:, i])
    for key in ("rmse", "rmse_burn_in"):
        for i in (2, 3):
            assert f"<td>{a.scores[key][i]:.5f}</td>" in view.readout
            assert f"<td>{b.scores[key][i]:.5f}</td>" in view.readout
            assert f"<td>{b.scores[key][i] - a.scores[key][i]:+.5f}</td>" in view.readout
    assert explorer.NO_STUDY in view.readout and view.png[:4] == b"\x89PNG"
    # a new seed: new numbers, again experiment.run's
    c2 = dataclasses.replace(c, seed=6)
    assert view.update(c2)
    np.testing.assert_array_equal(_lines(view.fig)[0][2],
                                  _direct(setup, c2, "enkf").result.mean[:, 2])
    assert view.answer.controls == c2 and view.runs == 2


@pytest.mark.parametrize(("change", "message"), [
    ({"guess_omega_sd": 0.0}, "explorer controls: key 'guess_omega_sd': got 0.0; expected a "
                              "positive number in rad/s"),
    ({"dt": 0.03}, "explorer controls: key 'duration': got 2.0; expected a whole number of time "
                   "steps of dt = 0.03 s"),
    ({"ensemble_size": 10**7}, "explorer controls: key 'ensemble_size': got 10000000; expected "
                               "runs that fit in memory (a single run of 10000000 members over "
                               "100 steps, keeping every ensemble: about 88.2 GiB; the limit "
                               "is 8.0 GiB, runs.yaml key 'limits.memory')"),
])
def test_a_bad_value_shows_its_one_line_message_and_keeps_the_last_good_figure(
        good, change, message):
    view, setup = good, good.setup
    png, readout, lines = view.png, view.readout, _lines(view.fig)
    assert not view.update(_short(setup, **change))
    assert view.message == message
    assert view.png == png and view.readout == readout
    for before, after in zip(lines, _lines(view.fig), strict=True):
        for x, y in zip(before, after, strict=True):
            np.testing.assert_array_equal(x, y)
    assert "\n" not in explorer.message_html(view.message)


def test_params_gives_the_same_message_for_the_same_bad_duration(good):
    with pytest.raises(params.ParamsError) as err:
        params.check_duration(2.0, 0.03, f"{explorer.WHERE}: key 'duration'")
    assert not good.update(_short(good.setup, dt=0.03)) and good.message == str(err.value)
    assert good.update(_short(good.setup, seed=9)) and good.message == ""  # good again: redrawn


def test_the_readout_names_the_nearest_study_point_and_its_verdict(setup, tmp_path):
    seeds = np.arange(1000, 1010)
    rng = np.random.default_rng(0)

    def cell(method, n, offset):
        rmse = 0.02 + 0.001 * rng.random((10, 4)) + offset
        return results.Cell(method, n, "free", seeds, {"rmse": rmse, "rmse_burn_in": rmse / 2})

    d = params.default_point(setup)
    points = [results.StudyPoint(dataclasses.replace(d, r_sd=r),
                                 results.Cells([cell("enkf", n, 0.0) for n in (20, 200)]
                                               + [cell("enkf_sr", n, -0.005) for n in (20, 200)]),
                                 1000, 100, 1.0) for r in (0.001, 0.015)]
    study = results.Study(results.Records(points), ("enkf", "enkf_sr"), (20, 200), seeds, 1.0)
    results.write_study(tmp_path / "study" / "maps", study)
    artifacts.write_manifest(tmp_path / "study" / "maps", "h")
    assert explorer.load_study(tmp_path / "none") is None
    found = explorer.load_study(tmp_path / "study")
    note = explorer.study_note(setup, _short(setup, r_sd=0.012, ensemble_size=300), found)
    assert note.startswith(f"nearest study point {points[1].name}, N = 200: EnKF-SR − EnKF "
                           "over 10 seeds, all steps: ω1 ")
    assert note.count("supported") == 4  # omega1, omega2 in both windows
    at = dataclasses.replace(explorer.defaults(setup), r_sd=0.001, ensemble_size=20)
    exact = explorer.study_note(setup, at, found)
    assert exact.startswith(f"at the study point {points[0].name}, N = 20:")

def test_an_update_draws_over_a_kept_background_the_picture_of_a_full_draw(setup):
    view = explorer.View(setup)
    assert view.update(_short(setup)) and view.plot.full_draws == 1
    assert view.update(_short(setup, seed=6))  # the axes held: only the data drawn again
    assert view.plot.full_draws == 1
    assert view.png == view.plot.render(full=True) and view.plot.full_draws == 2
    for ax in view.fig.axes:  # the data drawn lie within the limits kept
        lo, hi = ax.get_ylim()
        for line in ax.lines[:2]:
            y = np.asarray(line.get_ydata())[round(setup.study_grid.burn_in / 0.02):]
            assert lo <= y.min() and y.max() <= hi
    with Image.open(io.BytesIO(view.png)) as image:  # the canvas's pixels, losslessly
        assert image.mode == "RGB"
        np.testing.assert_array_equal(np.asarray(image),
                                      np.asarray(view.plot.canvas.buffer_rgba())[:, :, :3])
    assert view.update(_short(setup, method_b="enkf_sr", method_a="enkf_sr"))  # new names
    assert view.plot.full_draws == 3
    assert [t.get_text() for t in view.plot.legend.get_texts()][1:3] == ["EnKF-SR",
                                                                        "EnKF-SR (B)"]


def test_nice_limits_round_out_and_hold_while_the_data_fill_them():
    assert explorer.nice_up(0.013) == pytest.approx(0.015)
    assert explorer.nice_up(3e-5) == pytest.approx(3e-5) and explorer.nice_up(0.0) == 1.0
    lo, hi = explorer.nice_limits(-0.07, 1.0)
    assert (lo, hi) == pytest.approx((-0.25, 1.25))  # padded, in steps of 0.25
    assert explorer.nice_limits(0.0, 0.8, (lo, hi)) == (lo, hi)  # 0.8 of 1.5: held
    assert explorer.nice_limits(0.0, 0.3, (lo, hi)) != (lo, hi)  # too little of them
    assert explorer.nice_limits(0.0, 1.3, (lo, hi)) != (lo, hi)  # outside
    assert explorer.nice_limits(np.nan, 1.0) == (-1.0, 1.0)



def test_pending_changes_coalesce_into_one_update():
    pending = explorer.Pending()
    assert pending.submit(1) and not pending.submit(2) and not pending.submit(3)
    assert pending.take() == 3 and pending.take() is None
    assert pending.submit(4) and pending.take() == 4


# ----------------------------------------------------------------------------- the notebook
def _cell(source):
    return nbformat.v4.new_code_cell(source)


def _printed(cell):
    return json.loads("".join(o.get("text", "") for o in cell.outputs
                              if o.get("output_type") == "stream"))


STATE = ("import json\nprint(json.dumps({'runs': view.runs, 'message': message.value, "
         "'readout': readout.value, 'png': len(image.value), 'omega1_b': "
         "view.fig.axes[0].lines[2].get_ydata().tolist(), 'omega2_a': "
         "view.fig.axes[1].lines[1].get_ydata().tolist()}))")


@pytest.fixture(scope="module")
def executed(tmp_path_factory):
    """notebooks/explore.py run by nbclient (no study results), then a burst of three widget
    changes, then a bad value, each followed by a wait longer than the debounce."""
    nb = jupytext.read(ROOT / "notebooks" / "explore.py")
    at = next(i for i, c in enumerate(nb.cells) if "parameters" in c.metadata.get("tags", []))
    empty = tmp_path_factory.mktemp("no-study")
    nb.cells.insert(at + 1, _cell(f"study_dir = {str(empty)!r}"))
    nb.cells += [
        _cell(STATE),
        _cell("import asyncio\ncontrols['seed'].value = 5\ncontrols['ensemble_size'].value = 100"
              "\ncontrols['duration'].value = 2.0\nawait asyncio.sleep(2 * debounce + 0.5)"),
        _cell(STATE),
        _cell("controls['guess_omega_sd'].value = 0.0\nawait asyncio.sleep(2 * debounce + 0.5)"),
        _cell(STATE),
    ]
    start = time.perf_counter()
    NotebookClient(nb, kernel_name="armlib", timeout=300,
                   resources={"metadata": {"path": str(ROOT / "notebooks")}}).execute()
    return nb, time.perf_counter() - start


def test_the_notebook_runs_with_its_widget_state_stored(executed):
    nb, _ = executed
    state = nb.metadata["widgets"]["application/vnd.jupyter.widget-state+json"]["state"]
    assert len(state) > 10  # every control, the readout, the image
    outputs = [o for c in nb.cells if c.cell_type == "code" for o in c.outputs]
    assert not [o for o in outputs if o["output_type"] == "error"]
    assert "Traceback" not in json.dumps(outputs)


def test_widget_changes_rerun_once_and_give_experiment_run(executed, setup):
    nb, _ = executed
    first, after, bad = (_printed(c) for c in nb.cells[-5::2])
    assert first["runs"] == 1 and first["png"] > 10_000 and explorer.NO_STUDY in first["readout"]
    assert after["runs"] == 2  # three changes within the debounce: one update
    c = dataclasses.replace(explorer.defaults(setup), seed=5, ensemble_size=100, duration=2.0)
    a, b = (_direct(setup, c, m) for m in (c.method_a, c.method_b))
    assert after["omega1_b"] == b.result.mean[:, 2].tolist()
    assert after["omega2_a"] == a.result.mean[:, 3].tolist()
    assert f"<td>{b.scores['rmse'][2]:.5f}</td>" in after["readout"]
    assert f"<td>{b.scores['rmse'][2] - a.scores['rmse'][2]:+.5f}</td>" in after["readout"]
    assert after["readout"] != first["readout"] and after["message"] == first["message"]
    # a spread of 0: the one-line message, the last good figure and readout kept
    assert ("explorer controls: key &#x27;guess_omega_sd&#x27;: got 0.0; expected a positive "
            "number in rad/s") in bad["message"]
    assert bad["readout"] == after["readout"] and bad["omega1_b"] == after["omega1_b"]
    assert bad["png"] == after["png"]


# ----------------------------------------------------------------------------- the browser


def _git_status() -> str:
    return subprocess.run(["git", "-C", str(ROOT), "status", "--porcelain"],
                          capture_output=True, text=True).stdout


def test_make_explore_serves_the_page_to_a_browser_and_stops_whole(setup):
    if not Path("/usr/bin/chromium").exists():
        if REQUIRED:
            pytest.fail("ARMLIB_REQUIRE_BROWSER=1 but /usr/bin/chromium is missing")
        pytest.skip("Debian's chromium is not installed (apt-get install chromium)")
    from browsercheck import CHROMIUM
    from playwright.sync_api import sync_playwright
    from viewercheck import VIEWER_ARGS

    port, before = free_port(), _git_status()
    proc = subprocess.Popen([sys.executable, str(ROOT / "tools" / "explore.py")],
                            stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True,
                            cwd=ROOT, env=os.environ | {"PORT": str(port)},
                            start_new_session=True)
    family: list[int] = []
    try:
        line = proc.stdout.readline()
        assert f"open http://127.0.0.1:{port}/" in line, line
        outside: list[str] = []
        with sync_playwright() as pw:
            browser = pw.chromium.launch(executable_path=CHROMIUM, args=VIEWER_ARGS,
                                         headless=True)  # while Voila starts
            try:
                deadline = time.monotonic() + 60
                while not listening(port):
                    assert time.monotonic() < deadline and proc.poll() is None, \
                        proc.stdout.read()
                    time.sleep(0.2)
                page = browser.new_page(viewport={"width": 1300, "height": 1000})

                def route(r):
                    if r.request.url.startswith(("http://127.0.0.1:", "ws://127.0.0.1:",
                                                 "data:", "blob:")):
                        return r.continue_()
                    outside.append(r.request.url)
                    return r.abort()

                page.route("**/*", route)
                page.goto(f"http://127.0.0.1:{port}/", timeout=240_000)
                readout = page.locator(".explorer-readout")
                readout.wait_for(timeout=240_000)
                page.wait_for_function("() => [...document.images].some(i => i.complete && "
                                       "i.naturalWidth > 500)", timeout=60_000)
                family = [c.pid for c in psutil.Process(proc.pid).children(recursive=True)]
                first = readout.inner_text()
                size = page.locator(".widget-text", has_text="N (members)").locator("input")
                size.fill("200")
                size.press("Enter")
                page.wait_for_function("(t) => document.querySelector('.explorer-readout')"
                                       ".innerText !== t", arg=first, timeout=60_000)
                c = dataclasses.replace(explorer.defaults(setup), ensemble_size=200)
                want = _direct(setup, c, c.method_b).scores["rmse"][2]
                assert f"{want:.5f}" in readout.inner_text()
                src = page.evaluate("() => [...document.images].map(i => i.src)")
                page.screenshot(path=str(SHOT), full_page=True)
                size.fill("1")  # a bad value: the message, the figure kept
                size.press("Enter")
                page.locator(".explorer-message", has_text="got 1").wait_for(timeout=30_000)
                text = page.locator(".explorer-message").inner_text()
                assert ("explorer controls: key 'ensemble_size': got 1; expected an integer "
                        ">= 2 in members") in text
                assert page.evaluate("() => [...document.images].map(i => i.src)") == src
                assert "Traceback" not in page.inner_text("body")
            finally:
                browser.close()
        # Voila's page template links Font Awesome's icon stylesheets from a CDN: refused here
        # (nothing else leaves the machine), the page works without them (no control has an icon)
        assert all(u.startswith(FONT_AWESOME) for u in outside), outside
    finally:
        if proc.poll() is None:
            os.kill(proc.pid, signal.SIGINT)  # as Ctrl-C in make's terminal
        out, _ = proc.communicate(timeout=60)
    assert "server stopped" in out
    assert not listening(port)
    assert family and not [p for p in family if psutil.pid_exists(p)
                           and psutil.Process(p).status() != psutil.STATUS_ZOMBIE]
    assert SHOT.stat().st_size > 20_000
    assert _git_status() == before  # exploring changes no tracked file

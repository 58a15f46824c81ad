"""Validation of params/: every bad input is one line naming file, key, value and expectation."""

import builtins
import dataclasses
import io
import os
import shutil
import subprocess
import sys
from pathlib import Path
from unittest import mock

import numpy as np
import pytest
import yaml
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from armlib.pipeline import driver, params, schema

ROOT = Path(__file__).resolve().parents[2]


@pytest.fixture
def folder(tmp_path):
    shutil.copytree(ROOT / "params", tmp_path / "p")
    return tmp_path / "p"


def edit(folder: Path, name: str, change) -> None:
    data = yaml.safe_load((folder / name).read_text())
    change(data)
    (folder / name).write_text(yaml.safe_dump(data, sort_keys=False))


def test_defaults_load(setup):
    assert len(setup.runs) == 8 and len(setup.monte_carlo) == 18
    assert setup.arm.m1 == 1.4 and setup.noise.H.shape == (2, 4)
    origins = {r["key"]: r["origin"] for r in setup.table}
    assert origins["table1.ensemble_sizes"] == "paper" and origins["paper.m"] == "assumed"


def test_the_arms_are_built_from_their_lists(setup):
    # Winter's table for a 70 kg, 1.75 m adult: upper arm 0.028 M, 0.186 H, Lg 0.436 L, ...
    human = setup.human_arm
    assert human.n == 3
    np.testing.assert_allclose(human.m, [1.96, 1.12, 0.42], rtol=1e-15)
    np.testing.assert_allclose(human.L, [0.3255, 0.2555, 0.189], rtol=1e-15)
    np.testing.assert_allclose(human.Lg, [0.141918, 0.109865, 0.095634], rtol=1e-15)
    np.testing.assert_allclose(human.I, [1.96 * (0.322 * 0.3255) ** 2, 1.12 * (0.303 * 0.2555) ** 2,
                                         0.42 * (0.297 * 0.189) ** 2], rtol=1e-14)
    # the family keeps its total mass and length; each joint's viscosity falls as n^-3
    for n in (2, 5, 16):
        c = setup.chain_family.chain(n)
        assert c.n == n and sum(c.m) == pytest.approx(2.4) and sum(c.L) == pytest.approx(0.63)
        np.testing.assert_allclose(c.B_matrix, 0.05 * (2 / n) ** 3 * np.eye(n), rtol=1e-15)
        np.testing.assert_allclose(c.I, np.array(c.m) * np.array(c.L) ** 2 / 12, rtol=1e-15)


def _third_link(arm):
    for key, value in (("m", 0.5), ("L", 0.2), ("Lg", 0.1), ("I", 0.001)):
        arm[key]["value"].append(value)
    arm["B"]["value"] = np.eye(3).tolist()


CASES = [
    ("study.yaml", lambda d: d["calibration"]["targets"].update(value="enkf-250"), "key 'calibration.targets': got 'enkf-250'; expected a cell of paper.yaml's table1 (enkf-200, enkf-300, enkf_sr-200, enkf_sr-300)"),
    ("study.yaml", lambda d: d["calibration"]["targets"].update(value=200), "key 'calibration.targets': got 200; expected a name (a non-empty one-line text)"),
    ("arm.yaml", lambda d: d["paper"]["m"].update(value=[-1.4, 1.0]), "key 'paper.m': got [-1.4, 1.0]; expected a list of at most 20 positive masses (one per link) (a positive number) in kg"),
    ("arm.yaml", lambda d: d["paper"]["L"].update(value="thirty"), "key 'paper.L': got 'thirty'; expected a list of at most 20 positive lengths (one per link) in m"),
    ("arm.yaml", lambda d: d["paper"]["L"].update(unit="cm"), "key 'paper.L.unit': got 'cm'; expected 'm'"),
    ("arm.yaml", lambda d: d["paper"].pop("Lg"), "key 'paper.Lg': missing"),
    ("arm.yaml", lambda d: d["paper"].update(m3={"value": 1, "unit": "kg", "source": "x"}), "key 'paper.m3': unknown key"),
    ("arm.yaml", lambda d: d["paper"]["B"].update(value=[[0.05, 0.1], [0.1, 0.05]]), "key 'paper.B': got [[0.05, 0.1], [0.1, 0.05]]; expected a symmetric positive semidefinite matrix in N m s/rad"),
    ("arm.yaml", lambda d: d["paper"]["I"].pop("source"), "key 'paper.I': got {'value': [0.00806, 0.0194], 'unit': 'kg m^2'}; expected a mapping with exactly value, unit and source"),
    ("arm.yaml", lambda d: d["paper"]["L"].update(value=[0.3, 0.33, 0.2]), "key 'paper.L': got 3 values; expected one per link, 2 as paper.m has"),
    ("arm.yaml", lambda d: _third_link(d["paper"]), "key 'paper.m': got 3 links; expected 2 (the paper's shoulder and elbow)"),
    ("arm.yaml", lambda d: d["paper"]["Lg"].update(value=[0.11, 0.5]), "key 'paper.Lg': got 0.5 for link 2; expected at most its length L = 0.33 in m"),
    ("arm.yaml", lambda d: d["human"]["B"].update(value=[[0.05, 0.0], [0.0, 0.05]]), "key 'human.B': got a 2x2 matrix; expected 3x3 (links x links)"),
    ("arm.yaml", lambda d: d["human"]["mass_fraction"].update(value=[0.01] * 21), "key 'human.mass_fraction': got [0.01, 0.01, 0.01, 0.01, 0.01, 0.01, 0.01, 0.01, 0.01, 0....; expected a list of at most 20 positive fractions (one per link)"),
    ("arm.yaml", lambda d: d["human"]["com_fraction"].update(value=[0.436, 1.2, 0.506]), "key 'human.com_fraction': got 1.2 for link 2; expected at most 1 (the centre of mass on the segment)"),
    ("arm.yaml", lambda d: d["chain"]["viscosity"].update(value=-0.05), "key 'chain.viscosity': got -0.05; expected a non-negative number in N m s/rad"),
    ("scenario.yaml", lambda d: d["dt"].update(value=0), "key 'dt': got 0; expected a positive number in s"),
    ("scenario.yaml", lambda d: d["duration"].update(value=-10.0), "key 'duration': got -10.0; expected a positive number in s"),
    ("scenario.yaml", lambda d: d["free"]["theta0"].update(value=[0.1]), "key 'free.theta0': got [0.1]; expected a list of 2 numbers in rad"),
    ("scenario.yaml", lambda d: d["reach"]["targets"].update(value=[[0.5, 0.5]]), "key 'reach.targets': got [[0.5, 0.5]]; expected hand targets the arm can reach"),
    ("noise.yaml", lambda d: d["R"].update(value=[[2.5e-5, 0], [0, -1e-6]]), "key 'R': got [[2.5e-05, 0], [0, -1e-06]]; expected a symmetric positive definite matrix in rad^2"),
    ("noise.yaml", lambda d: d["Q"]["value"][2].__setitem__(3, 1e-3), "expected a symmetric matrix"),
    ("noise.yaml", lambda d: d["H"].update(value=[[1, 0, 0], [0, 1, 0]]), "key 'H': got a 2x3 matrix; expected m x 4"),
    ("noise.yaml", lambda d: d["R"].update(value=[[1e-4]]), "key 'R': got a 1x1 matrix; expected 2x2 to fit H"),
    ("runs.yaml", lambda d: d["table1"]["ensemble_sizes"].update(value=[1, 300]), "key 'table1.ensemble_sizes': got [1, 300]; expected a list of integers >= 2 (an integer >= 2) in members"),
    ("runs.yaml", lambda d: d["table1"]["methods"].update(value=["enkf", "lstm"]), "key 'table1.methods': got ['enkf', 'lstm']; expected names from enkf, enkf_sr, pf, ekf, ukf, baseline (unknown: lstm)"),
    ("runs.yaml", lambda d: d["table1"]["scenarios"].update(value=["orbit"]), "expected names from free, reach (unknown: orbit)"),
    ("runs.yaml", lambda d: d["filter"]["sr_obs_cov"].update(value="approx"), "key 'filter.sr_obs_cov': got 'approx'; expected one of sampled, exact"),
    ("runs.yaml", lambda d: d["monte_carlo"]["seeds"].update(value=2.5), "key 'monte_carlo.seeds': got 2.5; expected an integer >= 2 in runs"),
]


@pytest.mark.parametrize(("name", "change", "expected"), CASES, ids=[c[2][:40] for c in CASES])
def test_bad_value_is_one_clear_line(folder, name, change, expected):
    edit(folder, name, change)
    with pytest.raises(params.ParamsError) as err:
        params.load(folder)
    message = str(err.value)
    assert "\n" not in message
    assert message.startswith(f"{folder / name}: ")
    assert expected in message


def test_missing_file_and_broken_yaml(folder):
    (folder / "noise.yaml").write_text("H: [[1, 0\n")
    with pytest.raises(params.ParamsError, match=r"noise.yaml: not valid YAML at line \d+"):
        params.load(folder)
    (folder / "noise.yaml").unlink()
    with pytest.raises(params.ParamsError, match="noise.yaml: cannot read"):
        params.load(folder)


def test_yaml_tags_are_not_executed(folder):
    (folder / "arm.yaml").write_text("m1: !!python/object/apply:os.system ['echo hi']\n")
    with pytest.raises(params.ParamsError, match="arm.yaml: not valid YAML"):
        params.load(folder)


def _yaml_values():
    scalars = st.one_of(st.none(), st.booleans(), st.integers(-10**6, 10**6),
                        st.floats(allow_nan=True, allow_infinity=True), st.text(max_size=8))
    return st.recursive(scalars, lambda inner: st.one_of(
        st.lists(inner, max_size=4), st.dictionaries(st.text(max_size=6), inner, max_size=4)),
        max_leaves=12)


@pytest.mark.slow
@settings(max_examples=150, deadline=None, suppress_health_check=[HealthCheck.function_scoped_fixture])
@given(file=st.sampled_from(["arm.yaml", "scenario.yaml", "noise.yaml", "runs.yaml"]),
       path_choice=st.integers(0, 10**6), value=_yaml_values(), mode=st.sampled_from(
           ["value", "leaf", "file"]))
def test_random_malformed_files_give_only_our_error(tmp_path_factory, file, path_choice, value,
                                                    mode):
    folder = tmp_path_factory.mktemp("h") / "p"
    shutil.copytree(ROOT / "params", folder)
    data = yaml.safe_load((folder / file).read_text())
    if mode == "file":
        data = value
    else:
        leaves = []

        def walk(d, prefix):
            for k, v in d.items():
                if isinstance(v, dict) and "value" not in v:
                    walk(v, prefix + [k])
                else:
                    leaves.append(prefix + [k])

        walk(data, [])
        where = leaves[path_choice % len(leaves)]
        node = data
        for k in where[:-1]:
            node = node[k]
        if mode == "value":
            node[where[-1]]["value"] = value
        else:
            node[where[-1]] = value
    (folder / file).write_text(yaml.safe_dump(data, sort_keys=False, allow_unicode=True))
    try:
        params.load(folder)
    except params.ParamsError as err:
        assert "\n" not in str(err) and str(err).startswith(str(folder / file))


# ----------------------------------------------------------------------------- hardening
GIB = 2**30


@pytest.fixture
def memory(monkeypatch):
    """A machine that says it has 1 kB available: the memory answers follow runs.yaml's
    limits.memory (8 GiB), never the machine."""
    real_open = builtins.open

    def tiny_meminfo(file, *args, **kwargs):
        if str(file) == "/proc/meminfo":
            return io.StringIO("MemTotal: 1 kB\nMemFree: 1 kB\nMemAvailable: 1 kB\n")
        return real_open(file, *args, **kwargs)

    monkeypatch.setattr(builtins, "open", tiny_meminfo)
    monkeypatch.setattr(os, "sysconf", lambda name: 1)


def sizes(key, value):
    return lambda d: d[key]["ensemble_sizes"].update(value=value)


LIMIT_CASES = [
    ("runs.yaml", sizes("table1", [20, 20]), "key 'table1.ensemble_sizes': got [20, 20]; expected a list of integers >= 2, each once (repeated: 20) in members"),
    ("runs.yaml", sizes("sweep", [10, 20, 10]), "key 'sweep.ensemble_sizes': got [10, 20, 10]; expected a list of integers >= 2, each once (repeated: 10) in members"),
    ("runs.yaml", lambda d: d["sweep"]["methods"].update(value=["enkf", "enkf_sr", "enkf"]), "key 'sweep.methods': got ['enkf', 'enkf_sr', 'enkf']; expected names from enkf, enkf_sr, pf, ekf, ukf, baseline, each once (repeated: enkf)"),
    ("runs.yaml", lambda d: d["table1"]["scenarios"].update(value=["free", "free"]), "key 'table1.scenarios': got ['free', 'free']; expected names from free, reach, each once (repeated: free)"),
    ("runs.yaml", lambda d: d["recording"]["max_ensemble_points"].update(value=0), "key 'recording.max_ensemble_points': got 0; expected an integer >= 1 in members"),
    ("noise.yaml", lambda d: d["R"].update(value=[[0, 0], [0, 0]]), "key 'R': got [[0, 0], [0, 0]]; expected a symmetric positive definite matrix in rad^2"),
    ("noise.yaml", lambda d: d["R"].update(value=[[1e-13, 1e-14], [0, 1e-13]]), "key 'R': got [[1e-13, 1e-14], [0, 1e-13]]; expected a symmetric matrix in rad^2"),
    ("scenario.yaml", lambda d: d["duration"].update(value=0.015), "key 'duration': got 0.015; expected a whole number of time steps of dt = 0.01 s"),
    ("scenario.yaml", lambda d: d["duration"].update(value=1e7), "key 'duration': got 10000000.0; expected at most 1000000 time steps of dt = 0.01 s (10000 s)"),
    ("scenario.yaml", lambda d: d["reach"]["targets"].update(value=[[0.1, 0] for _ in range(1001)]), "key 'reach.targets': got [[0.1, 0], [0.1, 0], [0.1, 0], [0.1, 0], [0.1, 0], [0.1, ...; expected a list of at most 1000 hand displacements [dx, dy] in m"),
    ("runs.yaml", lambda d: d["monte_carlo"]["seeds"].update(value=10**9), "key 'monte_carlo.seeds': got 1000000000; expected runs that fit in memory (the seed lists of 18 Monte Carlo executions, 8000000560 seeds in all: about 1.9 TiB; the limit is 8.0 GiB, runs.yaml key 'limits.memory')"),
    ("runs.yaml", sizes("table1", [200, 10**9]), "key 'table1.ensemble_sizes': got 1000000000; expected runs that fit in memory (a single run of 1000000000 members over 1000 steps, keeping every ensemble: about 34.8 TiB; the limit is 8.0 GiB, runs.yaml key 'limits.memory')"),
    ("runs.yaml", sizes("sweep", [10, 10**8]), "key 'sweep.ensemble_sizes': got 100000000; expected runs that fit in memory (the Monte Carlo enkf-100000000, in batches of 1 seed over 1000 steps: about 584.1 GiB; the limit is 8.0 GiB, runs.yaml key 'limits.memory')"),
    ("runs.yaml", lambda d: d["limits"]["memory"].update(value=0), "key 'limits.memory': got 0; expected a positive number in GiB"),
    ("runs.yaml", lambda d: d["limits"]["memory"].update(unit="GB"), "key 'limits.memory.unit': got 'GB'; expected 'GiB'"),
    ("runs.yaml", lambda d: d.pop("limits"), "key 'limits': missing"),
    ("scenario.yaml", lambda d: d["duration"].update(value=5000.0), "key 'duration': got 5000.0; expected runs that fit in memory (the Monte Carlo enkf-200, in batches of 100 seeds over 500000 steps: about 12.5 GiB; the limit is 8.0 GiB, runs.yaml key 'limits.memory')"),
]


@pytest.mark.parametrize(("name", "change", "expected"), LIMIT_CASES,
                         ids=[c[2][:50] for c in LIMIT_CASES])
def test_limits_are_one_clear_line(folder, memory, name, change, expected):
    edit(folder, name, change)
    with pytest.raises(params.ParamsError) as err:
        params.load(folder)
    assert str(err.value) == f"{folder / name}: {expected}"


BOMB = ("a: &a [x, x, x, x, x, x, x, x, x]\nb: &b [*a, *a, *a, *a, *a, *a, *a, *a, *a]\n"
        "c: &c [*b, *b, *b, *b, *b, *b, *b, *b, *b]\nd: [*c, *c, *c, *c, *c, *c, *c, *c, *c]\n")
ARM = (ROOT / "params" / "arm.yaml").read_text()
ARM_LINES = ARM.count("\n")


def text(content):
    return lambda path: path.write_text(content)


def symlink(target):
    def make(path):
        path.unlink()
        path.symlink_to(target)
    return make


def fifo(path):
    path.unlink()
    os.mkfifo(path)


def directory(path):
    path.unlink()
    path.mkdir()


FILE_CASES = [
    ("arm.yaml", text(BOMB), "line 1: got an anchor (&a); expected no anchors or aliases"),
    ("paper.yaml", text((ROOT / "params" / "paper.yaml").read_text() + BOMB), "line 8: got an anchor (&a); expected no anchors or aliases"),
    ("arm.yaml", text(ARM + "m3: *m1\n"), f"line {ARM_LINES + 1}: got an alias (*m1); expected no anchors or aliases"),
    ("arm.yaml", text("<<: {m1: 1}\n"), "line 1: got a merge key (<<); expected plain keys"),
    ("arm.yaml", text(ARM + "paper: {m: {value: 2.0, unit: kg, source: again}}\n"), f"key 'paper': defined twice (lines {ARM.splitlines().index('paper:') + 1} and {ARM_LINES + 1})"),
    ("runs.yaml", text("table1:\n  seed: {value: 1, unit: '1', source: x}\n  seed: {value: 2, unit: '1', source: x}\n"), "key 'table1.seed': defined twice (lines 2 and 3)"),
    ("scenario.yaml", text("reach: {targets: {value: [], unit: m, source: x, unit: m}}\n"), "key 'reach.targets.unit': defined twice (on line 1)"),
    ("paper.yaml", text("table1:\n  - {a: 1}\n  - {a: 1, a: 2}\n"), "key 'table1[1].a': defined twice (on line 3)"),
    ("arm.yaml", lambda p: p.write_bytes(ARM.encode().replace(b"Inertias", b"In\xe9rtias")), f"not valid UTF-8 at byte {ARM.index('Inertias') + 2} (line {ARM[:ARM.index('Inertias')].count(chr(10)) + 1})"),
    ("arm.yaml", text("m1: " + "[" * 10_000 + "\n"), "line 1: got lists or mappings nested more than 32 deep; expected at most 32 levels"),
    ("arm.yaml", text("m1: 2001-02-30\n"), "not valid YAML at line 1: cannot convert the value: day is out of range for month"),
    ("arm.yaml", text("m1: 1" + "0" * 5000 + "\n"), "not valid YAML at line 1: cannot convert the value: Exceeds the limit (4300 digits) for integer string conversion: value has 5001 digits"),
    ("arm.yaml", text(ARM + "#" * (1 << 18)), f"got a file of {len(ARM) + (1 << 18)} bytes; expected at most 262144 bytes"),
    ("arm.yaml", symlink("/dev/zero"), "got a character device (/dev/zero); expected a regular file"),
    ("noise.yaml", fifo, "got a FIFO; expected a regular file"),
    ("noise.yaml", directory, "got a directory; expected a regular file"),
    ("noise.yaml", lambda p: p.unlink(), "cannot read: No such file or directory"),
]


@pytest.mark.parametrize(("name", "make", "expected"), FILE_CASES,
                         ids=[c[2][:50] for c in FILE_CASES])
def test_bad_file_is_one_clear_line(folder, name, make, expected):
    make(folder / name)
    with pytest.raises(params.ParamsError) as err:
        params.load(folder)
    assert str(err.value) == f"{folder / name}: {expected}"


DURATIONS = [
    (float("nan"), "got nan; expected a positive finite number in s"),
    (-1.0, "got -1.0; expected a positive finite number in s"),
    (0.0, "got 0.0; expected a positive finite number in s"),
    (float("inf"), "got inf; expected a positive finite number in s"),
    (True, "got True; expected a positive finite number in s"),
    ("3", "got '3'; expected a positive finite number in s"),
    (0.015, "got 0.015; expected a whole number of time steps of dt = 0.01 s"),
    (1e5, "got 100000.0; expected at most 1000000 time steps of dt = 0.01 s (10000 s)"),
    (9000.0, "got 9000.0; expected runs that fit in memory (a single run of 300 members over 900000 steps, keeping every ensemble: about 9.1 GiB; the limit is 8.0 GiB, runs.yaml key 'limits.memory')"),
]


@pytest.mark.parametrize(("duration", "expected"), DURATIONS, ids=[repr(d[0]) for d in DURATIONS])
def test_duration_option_is_checked(memory, duration, expected):
    with pytest.raises(params.ParamsError) as err:
        params.load(ROOT / "params", duration=duration)
    assert str(err.value) == f"--duration: {expected}"


def test_notebook_run_is_checked_against_memory(setup, memory):
    with pytest.raises(params.ParamsError) as err:
        params.check_run(setup, scenario="free", method="enkf", ensemble_size=10**8, seed=1)
    assert str(err.value) == ("notebook parameters: key 'ensemble_size': got 100000000; expected "
                              "runs that fit in memory (a single run of 100000000 members over "
                              "1000 steps, keeping every ensemble: about 3.5 TiB; the limit is "
                              "8.0 GiB, runs.yaml key 'limits.memory')")


def _answers(*folders):
    """What `check` answers for each folder: ok with the plan's numbers, or the error line."""
    out = []
    for f in folders:
        try:
            s = params.load(f)
        except params.ParamsError as err:
            out.append(str(err))
        else:
            out.append(("ok", s.inputs_hash("runs.yaml", "study.yaml"), len(s.monte_carlo)))
    return out


@pytest.mark.parametrize(("meminfo", "pages"), [("MemAvailable: 1 kB", 1),
                                               ("MemAvailable: 1099511627776 kB", 2**40),
                                               ("", None)],
                         ids=["nothing-free", "1-PiB-free", "unreadable"])
def test_memory_answer_is_the_same_whatever_the_machine_says(folder, tmp_path, monkeypatch,
                                                             meminfo, pages):
    roomy, over = tmp_path / "roomy", tmp_path / "over"
    for f in (roomy, over):
        shutil.copytree(folder, f)
    edit(roomy, "runs.yaml", lambda d: d["limits"]["memory"].update(value=1000.0))
    edit(roomy, "runs.yaml", sizes("sweep", [10, 10**8]))  # about 584 GiB: within 1000 GiB
    edit(over, "runs.yaml", sizes("table1", [200, 10**9]))  # about 34.8 TiB: over 8 GiB
    before = _answers(folder, roomy, over)
    assert before[0][0] == before[1][0] == "ok" and "'limits.memory'" in before[2]
    real_open = builtins.open

    def machine_open(file, *args, **kwargs):
        if str(file) == "/proc/meminfo":
            if pages is None:
                raise PermissionError(13, "Permission denied", file)
            return io.StringIO(f"MemTotal: 1 kB\n{meminfo}\n")
        return real_open(file, *args, **kwargs)

    def sysconf(name):
        if pages is None:
            raise ValueError(name)
        return pages if "PAGES" in str(name) else 4096

    monkeypatch.setattr(builtins, "open", machine_open)
    monkeypatch.setattr(os, "sysconf", sysconf)
    assert _answers(folder, roomy, over) == before


@pytest.mark.slow
def test_check_never_asks_the_machine_for_its_memory(tmp_path):
    """`python -m armlib.pipeline check` (make check) opens no /proc/meminfo and asks sysconf
    for no page count (physical or available memory): the process fails if it tries."""
    hook = ("import os, runpy, sys\n"
            "def hook(event, args):\n"
            "    if event == 'open' and 'meminfo' in str(args[0]):\n"
            "        os._exit(7)\n"
            "sys.addaudithook(hook)\n"
            "real = os.sysconf\n"
            "os.sysconf = lambda name: os._exit(8) if 'PAGES' in str(name) else real(name)\n"
            "sys.argv = ['armlib.pipeline', 'check']\n"
            "runpy.run_module('armlib.pipeline', run_name='__main__')\n")
    proc = subprocess.run([sys.executable, "-c", hook], capture_output=True, text=True,
                          timeout=120, env=os.environ | {"PYTHONPATH": str(ROOT)})
    assert proc.returncode == 0, proc.stdout + proc.stderr
    assert proc.stdout.strip().endswith(": ok")


def test_a_lower_memory_limit_fails_with_one_line_naming_the_key(folder, setup):
    edit(folder, "runs.yaml", lambda d: d["limits"]["memory"].update(value=0.25))
    with pytest.raises(params.ParamsError) as err:
        params.load(folder)
    assert str(err.value) == (
        f"{folder / 'runs.yaml'}: key 'sweep.ensemble_sizes': got 3000; expected runs that fit "
        "in memory (the Monte Carlo enkf-3000, in batches of 20 seeds over 1000 steps: about "
        "364.8 MiB; the limit is 256.0 MiB, runs.yaml key 'limits.memory')")
    lower = dataclasses.replace(setup, limits=params.Limits(memory=0.01))
    with pytest.raises(params.ParamsError) as err:
        params.check_run(lower, scenario="free", method="enkf", ensemble_size=300, seed=1)
    assert str(err.value) == (
        "notebook parameters: key 'ensemble_size': got 300; expected runs that fit in memory "
        "(a single run of 300 members over 1000 steps, keeping every ensemble: about 12.2 MiB; the "
        "limit is 10.2 MiB, runs.yaml key 'limits.memory')")
    params.check_run(setup, scenario="free", method="enkf", ensemble_size=300, seed=1)


def test_typed_sections_are_the_files_sections(folder, setup):
    _, values, _ = schema.read_files(folder)
    for file, per in params.SECTIONS.items():
        assert list(per) == list(schema.SCHEMA[file])  # every section of the file, typed
        for name, (attr, cls) in per.items():
            section = getattr(setup, attr)
            assert type(section) is cls and dataclasses.is_dataclass(section)
            assert [f.name for f in dataclasses.fields(cls)] == list(schema.SCHEMA[file][name])
            for key, value in values[file][name].items():
                typed = getattr(section, key)
                assert (list(typed) if isinstance(typed, tuple) else typed) == value, (attr, key)
                assert not isinstance(typed, list | dict)  # frozen all the way down
            with pytest.raises(dataclasses.FrozenInstanceError):
                setattr(section, next(iter(values[file][name])), None)
    # one typed way to a value: the older mapping views are gone
    assert not hasattr(setup, "options") and not hasattr(setup, "study")
    assert setup.table1.ensemble_sizes == (200, 300) and setup.monte_carlo_options.first_seed == 1000
    assert setup.limits.memory == 8.0 and setup.filter.sr_obs_cov == "sampled"


def test_tiny_but_valid_covariance_is_accepted(folder):
    edit(folder, "noise.yaml", lambda d: d["R"].update(value=[[1e-13, 0], [0, 1e-13]]))
    assert params.load(folder).noise.R[0, 0] == 1e-13


@pytest.mark.parametrize(("bomb", "duration", "expected"), [
    (True, "1.0", "{folder}/arm.yaml: line 1: got an anchor (&a); expected no anchors or aliases"),
    (False, "0.015", "--duration: got 0.015; expected a whole number of time steps of dt = 0.01 s"),
    (False, "nan", "--duration: got nan; expected a positive finite number in s"),
])
def test_pipeline_check_prints_the_line_and_exits_2(folder, bomb, duration, expected, capsys):
    # the command line's own function here; its process once, in the test below
    if bomb:
        (folder / "arm.yaml").write_text(BOMB)
    assert driver.main(["check", "--params", str(folder), "--duration", duration]) == 2
    assert capsys.readouterr().err.strip().splitlines() == \
        ["error: " + expected.format(folder=folder)]


@pytest.mark.slow
def test_pipeline_check_as_a_process_prints_the_line_and_exits_2(folder):
    (folder / "arm.yaml").write_text(BOMB)
    proc = subprocess.run([sys.executable, "-m", "armlib.pipeline", "check", "--params",
                           str(folder)], capture_output=True, text=True,
                          timeout=120, env=os.environ | {"PYTHONPATH": str(ROOT)})
    assert proc.returncode == 2
    assert proc.stderr.strip().splitlines() == [
        f"error: {folder}/arm.yaml: line 1: got an anchor (&a); expected no anchors or aliases"]


def test_inputs_hash_follows_values_not_sources(folder):
    parts = ("arm.yaml", "scenario.yaml", "noise.yaml", "runs.yaml:filter", "paper.yaml")
    before = params.load(folder)
    noise = (folder / "noise.yaml").read_text()
    (folder / "noise.yaml").write_text("# a new comment\n" + noise.replace(
        "encoder noise sigma = 0.005 rad", "encoder noise: sigma 0.005 rad (datasheet)"))
    edit(folder, "paper.yaml", lambda d: d["table1"]["enkf-200"].update(source="paper, Tab. 1"))
    edit(folder, "runs.yaml", lambda d: d["monte_carlo"]["seeds"].update(value=99))
    edit(folder, "arm.yaml", lambda d: d["paper"]["m"]["value"].__setitem__(1, 1))  # 1 = 1.0
    after = params.load(folder)
    for part in parts:
        assert after.inputs_hash(part, extra=[1]) == before.inputs_hash(part, extra=[1]), part
    assert after.inputs_hash("runs.yaml") != before.inputs_hash("runs.yaml")
    assert after.inputs_hash("arm.yaml", extra=[2]) != before.inputs_hash("arm.yaml", extra=[1])
    # the runs read the paper's arm alone: another human arm re-runs none of them
    edit(folder, "arm.yaml", lambda d: d["human"]["body_mass"].update(value=80.0))
    again = params.load(folder)
    assert again.inputs_hash("arm.yaml:paper") == before.inputs_hash("arm.yaml:paper")
    assert again.inputs_hash("arm.yaml") != before.inputs_hash("arm.yaml")
    assert again.human_arm.m[0] == pytest.approx(0.028 * 80)
    edit(folder, "noise.yaml", lambda d: d["R"]["value"][0].__setitem__(0, 3e-5))
    assert params.load(folder).inputs_hash("noise.yaml") != before.inputs_hash("noise.yaml")


@pytest.mark.slow
@settings(max_examples=150, deadline=None)
@given(file=st.sampled_from(["arm.yaml", "scenario.yaml", "noise.yaml", "runs.yaml",
                             "paper.yaml"]),
       edits=st.lists(st.tuples(st.sampled_from(["replace", "insert", "delete"]),
                                st.integers(0, 10**6), st.binary(min_size=1, max_size=4)),
                      min_size=1, max_size=6),
       whole=st.none() | st.binary(max_size=200))
def test_random_bytes_give_only_our_error(tmp_path_factory, file, edits, whole):
    folder = tmp_path_factory.mktemp("b") / "p"
    shutil.copytree(ROOT / "params", folder)
    data = bytearray((folder / file).read_bytes() if whole is None else whole)
    for op, at, chunk in edits:
        i = at % (len(data) + 1)
        if op == "replace":
            data[i:i + len(chunk)] = chunk
        elif op == "insert":
            data[i:i] = chunk
        else:
            del data[i:i + len(chunk)]
    (folder / file).write_bytes(bytes(data))
    with mock.patch.object(schema, "MAX_STEPS", 10**4):  # a mutated duration stays quick
        try:
            params.load(folder)
        except params.ParamsError as err:
            assert "\n" not in str(err) and str(err).startswith(str(folder / file))

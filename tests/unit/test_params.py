"""Validation of params/: every bad input is one line naming file, key, value and expectation."""

import shutil
from pathlib import Path

import pytest
import yaml
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from armlib.pipeline import params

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
    assert origins["table1.ensemble_sizes"] == "paper" and origins["m1"] == "assumed"


CASES = [
    ("arm.yaml", lambda d: d["m1"].update(value=-1.4), "key 'm1': got -1.4; expected a positive number in kg"),
    ("arm.yaml", lambda d: d["L1"].update(value="thirty"), "key 'L1': got 'thirty'; expected a finite number in m"),
    ("arm.yaml", lambda d: d["L2"].update(unit="cm"), "key 'L2.unit': got 'cm'; expected 'm'"),
    ("arm.yaml", lambda d: d.pop("Lg1"), "key 'Lg1': missing"),
    ("arm.yaml", lambda d: d.update(m3={"value": 1, "unit": "kg", "source": "x"}), "key 'm3': unknown key"),
    ("arm.yaml", lambda d: d["B"].update(value=[[0.05, 0.1], [0.1, 0.05]]), "key 'B': got [[0.05, 0.1], [0.1, 0.05]]; expected a symmetric positive definite matrix"),
    ("arm.yaml", lambda d: d["I1"].pop("source"), "key 'I1': got {'value': 0.00806, 'unit': 'kg m^2'}; expected a mapping with exactly value, unit and source"),
    ("scenario.yaml", lambda d: d["dt"].update(value=0), "key 'dt': got 0; expected a positive number in s"),
    ("scenario.yaml", lambda d: d["duration"].update(value=-10.0), "key 'duration': got -10.0; expected a positive number in s"),
    ("scenario.yaml", lambda d: d["free"]["theta0"].update(value=[0.1]), "key 'free.theta0': got [0.1]; expected a list of 2 numbers in rad"),
    ("scenario.yaml", lambda d: d["reach"]["targets"].update(value=[[0.5, 0.5]]), "key 'reach.targets': got [[0.5, 0.5]]; expected hand targets the arm can reach"),
    ("noise.yaml", lambda d: d["R"].update(value=[[2.5e-5, 0], [0, -1e-6]]), "key 'R': got [[2.5e-05, 0], [0, -1e-06]]; expected a symmetric positive definite matrix in rad^2"),
    ("noise.yaml", lambda d: d["Q"]["value"][2].__setitem__(3, 1e-3), "expected a symmetric matrix"),
    ("noise.yaml", lambda d: d["H"].update(value=[[1, 0, 0], [0, 1, 0]]), "key 'H': got a 2x3 matrix; expected m x 4"),
    ("noise.yaml", lambda d: d["R"].update(value=[[1e-4]]), "key 'R': got a 1x1 matrix; expected 2x2 to fit H"),
    ("runs.yaml", lambda d: d["table1"]["ensemble_sizes"].update(value=[1, 300]), "key 'table1.ensemble_sizes': got [1, 300]; expected a list of integers >= 2 (an integer >= 2) in members"),
    ("runs.yaml", lambda d: d["table1"]["methods"].update(value=["enkf", "ukf"]), "key 'table1.methods': got ['enkf', 'ukf']; expected names from enkf, enkf_sr (unknown: ukf)"),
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

"""tools/compare_results.py: equal folders pass, a changed number or array is found."""

import importlib.util
import json
import shutil
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[2]
spec = importlib.util.spec_from_file_location("compare_results", ROOT / "tools/compare_results.py")
compare = importlib.util.module_from_spec(spec)
spec.loader.exec_module(compare)


def _reports(folder: Path) -> Path:
    cell = folder / "mc" / "enkf-200"
    cell.mkdir(parents=True)
    (cell / "mc.json").write_text(json.dumps({"date": "today", "scenarios": {"free": {
        "rmse_mean": {"omega1": 0.0374}, "batch_seconds_per_run_step": 2e-4}}}))
    np.savez(cell / "mc.npz", **{"free/rmse": np.arange(8.0).reshape(2, 4),
                                 "free/batch_seconds": np.array(1.5)})
    return folder


def test_equal_folders_and_machine_measurements_pass(tmp_path, capsys):
    old = _reports(tmp_path / "old")
    new = tmp_path / "new"
    shutil.copytree(old, new)
    data = json.loads((new / "mc/enkf-200/mc.json").read_text())
    data["date"], data["scenarios"]["free"]["batch_seconds_per_run_step"] = "later", 9.0
    data["cells"] = ["a field only the new files have"]
    (new / "mc/enkf-200/mc.json").write_text(json.dumps(data))
    np.savez(new / "mc/enkf-200/mc.npz", **{"free/rmse": np.arange(8.0).reshape(2, 4),
                                            "free/batch_seconds": np.array(7.0)})
    assert compare.main([str(old), str(new)]) == 0
    assert "0 differences" in capsys.readouterr().out


def test_a_changed_number_and_a_changed_array_are_found(tmp_path, capsys):
    old = _reports(tmp_path / "old")
    new = tmp_path / "new"
    shutil.copytree(old, new)
    data = json.loads((new / "mc/enkf-200/mc.json").read_text())
    data["scenarios"]["free"]["rmse_mean"]["omega1"] = 0.0374 * (1 + 1e-15)
    (new / "mc/enkf-200/mc.json").write_text(json.dumps(data))
    rmse = np.arange(8.0).reshape(2, 4)
    rmse[1, 3] += 1e-9
    np.savez(new / "mc/enkf-200/mc.npz", **{"free/rmse": rmse,
                                            "free/batch_seconds": np.array(1.5)})
    assert compare.main([str(old), str(new)]) == 1
    out = capsys.readouterr().out
    assert "rmse_mean.omega1" in out and "array free/rmse: differs" in out
    assert "2 differences" in out
    assert compare.main([str(old), str(new), "--rtol", "1e-6"]) == 0  # within a tolerance
    capsys.readouterr()
    # absolutely: the array's 1e-9 (at 7.0) passes atol 1e-8, not 1e-10
    assert compare.main([str(old), str(new), "--atol", "1e-8"]) == 0
    assert compare.main([str(old), str(new), "--atol", "1e-10"]) == 1
    out = capsys.readouterr().out
    assert "absolute 1e-09" in out and "1 differences (within rtol 0, atol 1e-10)" in out


def test_a_missing_file_fails(tmp_path, capsys):
    old = _reports(tmp_path / "old")
    (tmp_path / "new").mkdir()
    assert compare.main([str(old), str(tmp_path / "new")]) == 1
    assert "missing" in capsys.readouterr().out

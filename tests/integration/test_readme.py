"""The README's library example runs as written, from any folder, and gives the numbers it
promises."""

import re
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[2]


def test_readme_example_runs_from_another_folder(monkeypatch, capsys, tmp_path):
    text = (ROOT / "README.md").read_text()
    blocks = re.findall(r"```python\n(.*?)```", text, flags=re.S)
    assert blocks, "the README has no python example"
    example = blocks[0]
    assert len(example.strip().splitlines()) <= 12
    monkeypatch.chdir(tmp_path)  # params.load() finds the checkout's params/ from anywhere
    namespace: dict = {}
    exec(compile(example, "README.md", "exec"), namespace)
    rmse = np.array(namespace["metrics"].rmse(namespace["result"].mean, namespace["truth"].x[1:]))
    assert rmse.shape == (4,) and np.all(rmse[2:] < 0.1)
    assert capsys.readouterr().out.strip().startswith("[")

"""Compare the numbers of two reports folders: did a change of the code change any result?

    .venv/bin/python tools/compare_results.py OLD_REPORTS NEW_REPORTS [--rtol R] [--atol A]

Every result file both folders have (``*.npz`` arrays and the numbers of ``*.json``, in runs/,
mc/, study/, calibration/, dof/, closedloop/; the timing and the report are measurements of
the machine, not results) is compared value by value: equal bit for bit, or within ``--rtol``
and ``--atol`` (|new - old| <= atol + rtol |old|; both default 0: bit for bit). Fields that
are measurements of the machine or of the build (times, dates, versions, hashes) are left
out. Prints one line per differing value and a closing count; exit 1 if any value differs or
a file is missing from NEW_REPORTS.
"""

from __future__ import annotations

import argparse
import json
import sys
from collections.abc import Iterator
from pathlib import Path
from typing import Any

import numpy as np

#: Result folders compared; timing/ and report/ hold measurements of the machine.
FOLDERS = ("runs", "mc", "study", "calibration", "dof", "closedloop")
#: JSON keys (at any depth) that measure the machine or the build, not the numbers.
SKIPPED = {"date", "versions", "inputs_hash", "params_hash", "filter_seconds",
           "filter_cpu_seconds", "batch_seconds_per_run_step", "cpu_seconds", "fit_seconds",
           "manifest", "recording", "seconds"}
#: npz arrays that are wall or CPU times.
TIMED = ("batch_seconds", "seconds", "wall_seconds")


def _leaves(data: Any, prefix: str = "") -> Iterator[tuple[str, Any]]:
    """(dotted key, value) of every number, text or boolean of a JSON document."""
    if isinstance(data, dict):
        for k, v in data.items():
            if k not in SKIPPED:
                yield from _leaves(v, f"{prefix}{k}.")
    elif isinstance(data, list):
        for i, v in enumerate(data):
            yield from _leaves(v, f"{prefix}{i}.")
    else:
        yield prefix[:-1], data


def _differs(a: Any, b: Any, rtol: float, atol: float = 0.0) -> bool:
    if isinstance(a, bool) or isinstance(b, bool) or not isinstance(a, int | float) \
            or not isinstance(b, int | float):
        return a != b
    return not np.isclose(b, a, rtol=rtol, atol=atol) if rtol or atol else a != b


def compare_json(old: Path, new: Path, rtol: float, atol: float = 0.0) -> list[str]:
    """Differences between the shared numbers of two JSON files (keys only one has are not
    compared: a file may gain descriptive fields)."""
    a = dict(_leaves(json.loads(old.read_text())))
    b = dict(_leaves(json.loads(new.read_text())))
    return [f"{new}: {k}: {a[k]!r} -> {b[k]!r}" for k in sorted(a.keys() & b.keys())
            if _differs(a[k], b[k], rtol, atol)]


def compare_npz(old: Path, new: Path, rtol: float, atol: float = 0.0) -> list[str]:
    """Differences between two .npz files: every array of the old one, in the new one, equal."""
    out = []
    with np.load(old) as a, np.load(new) as b:
        for key in a.files:
            if key.rsplit("/", 1)[-1] in TIMED:
                continue
            if key not in b.files:
                out.append(f"{new}: array {key} missing")
                continue
            x, y = a[key], b[key]
            same = x.shape == y.shape and (
                np.allclose(y, x, rtol=rtol, atol=atol, equal_nan=True) if rtol or atol
                else np.array_equal(x, y, equal_nan=True))
            if not same:
                worst = worst_abs = float("nan")
                if x.shape == y.shape:
                    gap = np.abs(x - y)
                    worst = float(np.nanmax(gap / np.maximum(np.abs(x), 1e-300)))
                    worst_abs = float(np.nanmax(gap))
                out.append(f"{new}: array {key}: differs (shapes {x.shape}, {y.shape}; "
                           f"largest relative difference {worst:.3g}, absolute "
                           f"{worst_abs:.3g})")
    return out


def main(argv: list[str] | None = None) -> int:
    """Command line entry point: exit 0 if every shared number is the same."""
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("old", type=Path)
    ap.add_argument("new", type=Path)
    ap.add_argument("--rtol", type=float, default=0.0)
    ap.add_argument("--atol", type=float, default=0.0)
    args = ap.parse_args(argv)
    problems, files, values = [], 0, 0
    for folder in FOLDERS:
        for old in sorted((args.old / folder).rglob("*")):
            if old.suffix not in (".json", ".npz") or old.name == "manifest.json":
                continue
            new = args.new / old.relative_to(args.old)
            if not new.is_file():
                problems.append(f"{new}: missing")
                continue
            files += 1
            if old.suffix == ".json":
                values += sum(1 for _ in _leaves(json.loads(old.read_text())))
                problems += compare_json(old, new, args.rtol, args.atol)
            else:
                with np.load(old) as a:
                    values += sum(a[k].size for k in a.files)
                problems += compare_npz(old, new, args.rtol, args.atol)
    for p in problems:
        print(p)
    how = ("bit for bit" if not (args.rtol or args.atol)
           else f"within rtol {args.rtol:g}, atol {args.atol:g}")
    print(f"compared {files} files ({values} values) of {args.old} and {args.new}: "
          f"{len(problems)} differences ({how})")
    return 1 if problems else 0


if __name__ == "__main__":
    sys.exit(main())

"""Writes fail at once with the disk's own error, leave no temporary file, and never damage
the file they were replacing; modes follow the user's umask."""

import errno
import os

import numpy as np
import pytest

from armlib.pipeline import artifacts


def _no_space(*_args, **_kwargs):
    raise OSError(errno.ENOSPC, "No space left on device")


@pytest.mark.parametrize("where", ["fsync", "write"])
@pytest.mark.parametrize("writer", ["json", "npz", "manifest"])
def test_a_full_disk_raises_and_keeps_the_old_file(tmp_path, monkeypatch, where, writer):
    target = {"json": "a.json", "npz": "a.npz", "manifest": artifacts.MANIFEST}[writer]
    (tmp_path / "data.txt").write_text("data")
    (tmp_path / target).write_bytes(b"old")
    if where == "fsync":
        monkeypatch.setattr(os, "fsync", _no_space)
    else:
        real = os.fdopen

        def fdopen(fd, *args, **kwargs):
            f = real(fd, *args, **kwargs)
            f.write = _no_space
            return f

        monkeypatch.setattr(os, "fdopen", fdopen)
    with pytest.raises(OSError) as err:
        if writer == "json":
            artifacts.write_json(tmp_path / target, {"x": 1})
        elif writer == "npz":
            artifacts.save_npz(tmp_path / target, x=np.arange(3))
        else:
            artifacts.write_manifest(tmp_path, "hash")
    assert err.value.errno == errno.ENOSPC
    assert (tmp_path / target).read_bytes() == b"old"
    assert sorted(p.name for p in tmp_path.iterdir()) == sorted(["data.txt", target])


def test_files_and_folders_follow_the_umask(tmp_path):
    old = os.umask(0o022)
    try:
        folder = tmp_path / "run"
        folder.mkdir(mode=0o700)
        artifacts.write_json(folder / "m.json", {"x": 1})
        artifacts.make_readable(folder)
        assert (folder.stat().st_mode & 0o777, (folder / "m.json").stat().st_mode & 0o777) == \
            (0o755, 0o644)
    finally:
        os.umask(old)


def test_verified_refuses_what_the_manifest_does_not_vouch_for(tmp_path):
    artifacts.write_json(tmp_path / "m.json", {"x": 1})
    artifacts.write_manifest(tmp_path, "h")
    assert artifacts.verified(tmp_path, "m.json") == tmp_path / "m.json"
    assert artifacts.check_manifest(tmp_path, "h") is None
    assert artifacts.check_manifest(tmp_path, "other") == "stale"
    (tmp_path / "m.json").write_text('{"x": 2}\n')
    with pytest.raises(artifacts.Corrupt):
        artifacts.verified(tmp_path, "m.json")
    with pytest.raises(artifacts.Corrupt):
        artifacts.verified(tmp_path, "not-listed.json")

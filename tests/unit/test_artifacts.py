"""Writes fail at once with the disk's own error, leave no temporary file, and never damage
the file they were replacing; modes follow the user's umask; the file and then its folder are
fsynced; the free space is checked before a file of known size is written."""

import errno
import os
import shutil
import stat

import numpy as np
import pytest

from armlib.pipeline import artifacts, atomic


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


def test_the_writer_fsyncs_the_file_and_then_its_folder(tmp_path, monkeypatch):
    synced = []
    real = os.fsync

    def fsync(fd):
        synced.append("folder" if stat.S_ISDIR(os.fstat(fd).st_mode) else "file")
        real(fd)

    monkeypatch.setattr(os, "fsync", fsync)
    artifacts.write_json(tmp_path / "a.json", {"x": 1})
    assert synced == ["file", "folder"]
    synced.clear()
    atomic.write_with(tmp_path / "b.bin", lambda f: f.write(b"b"))
    assert synced == ["file", "folder"]


def test_too_little_free_space_is_one_line_before_a_byte_is_written(tmp_path, monkeypatch):
    (tmp_path / "a.json").write_bytes(b"old")
    monkeypatch.setattr(shutil, "disk_usage",
                        lambda _: shutil._ntuple_diskusage(10**6, 10**6 - 10, 10))
    with pytest.raises(OSError) as err:
        atomic.write_bytes(tmp_path / "a.json", b"x" * 11)
    assert err.value.errno == errno.ENOSPC
    message = str(err.value)
    assert "\n" not in message and str(tmp_path / "a.json") in message
    assert "No space left on device (11 bytes needed, 10 free)" in message
    assert [p.name for p in tmp_path.iterdir()] == ["a.json"]
    assert (tmp_path / "a.json").read_bytes() == b"old"
    atomic.write_bytes(tmp_path / "a.json", b"x" * 10)  # exactly the room there is
    assert (tmp_path / "a.json").read_bytes() == b"x" * 10


def test_a_missing_folder_is_made_or_refused_as_asked(tmp_path):
    atomic.write_bytes(tmp_path / "new" / "a.bin", b"a")
    assert (tmp_path / "new" / "a.bin").read_bytes() == b"a"
    with pytest.raises(OSError) as err:
        atomic.write_bytes(tmp_path / "no" / "a.bin", b"a", what="recording", make_folder=False)
    assert err.value.errno == errno.ENOENT
    assert "cannot write recording" in str(err.value) and str(tmp_path / "no") in str(err.value)
    assert not (tmp_path / "no").exists()


def test_an_error_in_the_callback_leaves_nothing(tmp_path):
    def boom(f):
        f.write(b"half")
        raise KeyboardInterrupt

    with pytest.raises(KeyboardInterrupt):
        atomic.write_with(tmp_path / "a.bin", boom)
    assert list(tmp_path.iterdir()) == []

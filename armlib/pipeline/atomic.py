"""The application's one way to write a file: whole or not at all.

``write_bytes(path, data)`` and ``write_with(path, write)`` write into a new hidden temporary
file next to ``path`` (``.NAME.HEX.tmp``, created exclusively, its mode from the user's umask),
flush and fsync it, rename it onto ``path`` and fsync the folder, so that after a crash or
power loss ``path`` holds either its old contents or the complete new ones. When the size is
known beforehand (``write_bytes``) the free space is checked first, so a large file on a full
disk fails before a byte is written. Every failure (no space, an unwritable or missing folder,
an I/O error at write or at fsync) is one ``OSError`` with the disk's errno, naming ``path``, in
one line; the temporary file is removed and an existing ``path`` is left untouched.

A process killed outright (SIGKILL) between the creation and the rename may leave the hidden
temporary file behind; ``path`` itself is never half-written.
"""

from __future__ import annotations

import errno
import os
import shutil
import uuid
from collections.abc import Callable
from pathlib import Path
from typing import BinaryIO

__all__ = ["fsync_folder", "write_bytes", "write_with"]


def _temp_path(path: Path) -> Path:
    """Create (exclusively, mode 0666 less the umask) and return an empty file next to
    ``path``."""
    while True:
        tmp = path.with_name(f".{path.name}.{uuid.uuid4().hex[:12]}.tmp")
        try:
            fd = os.open(tmp, os.O_WRONLY | os.O_CREAT | os.O_EXCL, 0o666)
        except FileExistsError:
            continue
        os.close(fd)
        return tmp


def fsync_folder(folder: Path) -> None:
    """Flush ``folder``'s entries (a rename into it, a new file) to disk."""
    fd = os.open(folder, os.O_RDONLY | os.O_DIRECTORY)
    try:
        os.fsync(fd)
    finally:
        os.close(fd)


def _fill(tmp: Path, write: Callable[[BinaryIO], object]) -> None:
    """Write the temporary file ``tmp`` through ``write`` and fsync it (the point where a full
    disk or an I/O error shows)."""
    with os.fdopen(os.open(tmp, os.O_WRONLY | os.O_TRUNC), "wb") as f:
        write(f)
        f.flush()
        os.fsync(f.fileno())


def _failure(err: OSError, path: Path, what: str) -> OSError:
    """``err`` as one line naming ``path``, its errno kept."""
    return OSError(err.errno, f"cannot write {what}: {err.strerror or err}", str(path))


def _check_space(path: Path, size: int, what: str) -> None:
    try:
        free = shutil.disk_usage(path.parent).free
    except OSError as err:
        raise _failure(err, path, what) from err
    if free < size:
        raise OSError(errno.ENOSPC, f"cannot write {what}: {os.strerror(errno.ENOSPC)} "
                                    f"({size} bytes needed, {free} free)", str(path))


def write_with(path: str | os.PathLike[str], write: Callable[[BinaryIO], object], *,
               what: str = "file", size: int | None = None, make_folder: bool = True) -> None:
    """Write ``path`` atomically: ``write(f)`` fills a binary file object. ``size``: the number
    of bytes it will write, if known (the free space is checked against it first). ``what``
    names the file in the error message ("cannot write WHAT: ..."). ``make_folder``: create
    ``path``'s folder if it is missing (else a missing folder is an error)."""
    path = Path(path)
    try:
        if make_folder:
            path.parent.mkdir(parents=True, exist_ok=True)
    except OSError as err:
        raise _failure(err, path, what) from err
    if size is not None:
        _check_space(path, size, what)
    try:
        tmp = _temp_path(path)
    except OSError as err:
        raise _failure(err, path, what) from err
    try:
        _fill(tmp, write)
        os.replace(tmp, path)
        fsync_folder(path.parent)
    except OSError as err:
        tmp.unlink(missing_ok=True)
        raise _failure(err, path, what) from err
    except BaseException:
        tmp.unlink(missing_ok=True)
        raise


def write_bytes(path: str | os.PathLike[str], data: bytes, *, what: str = "file",
                make_folder: bool = True) -> None:
    """Write ``data`` to ``path`` atomically, after checking there is room for it (see
    ``write_with``)."""
    write_with(path, lambda f: f.write(data), what=what, size=len(data),
               make_folder=make_folder)

"""Read one small YAML file safely: the parameter files' reader.

``read_yaml(path)`` accepts only a regular file of at most ``MAX_BYTES`` that is valid UTF-8 and
plain YAML: no anchors or aliases (an alias bomb cannot expand), no duplicate keys (at any
level), no merge keys, no nesting deeper than ``MAX_DEPTH``, no tags beyond PyYAML's safe ones.
Anything else raises ``ReadError`` with one line naming the file and the place.
"""

from __future__ import annotations

import copy
import functools
import os
import stat
from pathlib import Path
from typing import Any

import yaml
from yaml.constructor import ConstructorError
from yaml.nodes import MappingNode, Node, ScalarNode, SequenceNode

__all__ = ["MAX_BYTES", "MAX_DEPTH", "ReadError", "read_yaml"]

#: Largest file read (bytes): the parameter files are a few kB (and PyYAML reads ~100 kB/s).
MAX_BYTES = 1 << 18
#: Deepest nesting of lists and mappings (the parameter files use 4).
MAX_DEPTH = 32

_KINDS = ((stat.S_ISDIR, "a directory"), (stat.S_ISCHR, "a character device"),
          (stat.S_ISBLK, "a block device"), (stat.S_ISFIFO, "a FIFO"),
          (stat.S_ISSOCK, "a socket"))


class ReadError(ValueError):
    """A file that is not a small, plain YAML text: one line, starting with the file's path."""


def _kind(mode: int) -> str:
    return next((what for test, what in _KINDS if test(mode)), "not a regular file")


def _read_bytes(path: Path) -> bytes:
    """The bytes of a regular file of at most MAX_BYTES; never blocks on a FIFO or device."""
    try:
        info = os.stat(path)  # follows symlinks: the target is what would be read
    except OSError as err:
        raise ReadError(f"{path}: cannot read: {err.strerror or err}") from None
    target = f" ({os.path.realpath(path)})" if os.path.islink(path) else ""
    if not stat.S_ISREG(info.st_mode):
        raise ReadError(f"{path}: got {_kind(info.st_mode)}{target}; expected a regular file")
    if info.st_size > MAX_BYTES:
        raise ReadError(f"{path}: got a file of {info.st_size} bytes; expected at most "
                        f"{MAX_BYTES} bytes")
    try:  # non-blocking and checked again: the path may have been swapped since the stat
        fd = os.open(path, os.O_RDONLY | getattr(os, "O_NONBLOCK", 0))
    except OSError as err:
        raise ReadError(f"{path}: cannot read: {err.strerror or err}") from None
    try:
        info = os.fstat(fd)
        if not stat.S_ISREG(info.st_mode):
            raise ReadError(f"{path}: got {_kind(info.st_mode)}; expected a regular file")
        with os.fdopen(fd, "rb", closefd=False) as f:
            data = f.read(MAX_BYTES + 1)
    except OSError as err:
        raise ReadError(f"{path}: cannot read: {err.strerror or err}") from None
    finally:
        os.close(fd)
    if len(data) > MAX_BYTES:
        raise ReadError(f"{path}: got a file of more than {MAX_BYTES} bytes; expected at most "
                        f"{MAX_BYTES} bytes")
    return data


def _decode(path: Path, data: bytes) -> str:
    try:
        return data.decode("utf-8")
    except UnicodeDecodeError as err:
        line = data[:err.start].count(b"\n") + 1
        raise ReadError(f"{path}: not valid UTF-8 at byte {err.start} (line {line})") from None


class _Refused(Exception):
    """Valid YAML that parameter files must not use (message without the path)."""


def _key_text(key: Any) -> str:
    return key if isinstance(key, str) and key.isprintable() else repr(key)


class _StrictLoader(yaml.SafeLoader):
    """SafeLoader without anchors, aliases, merge keys, duplicate keys or deep nesting."""

    def __init__(self, stream: str) -> None:
        super().__init__(stream)
        self._depth = 0

    def compose_node(self, parent: Node | None, index: Any) -> Node:
        event = self.peek_event()
        line = event.start_mark.line + 1
        if isinstance(event, yaml.AliasEvent):
            raise _Refused(f"line {line}: got an alias (*{event.anchor}); expected no anchors "
                           "or aliases")
        if getattr(event, "anchor", None) is not None:
            raise _Refused(f"line {line}: got an anchor (&{event.anchor}); expected no anchors "
                           "or aliases")
        if self._depth >= MAX_DEPTH:
            raise _Refused(f"line {line}: got lists or mappings nested more than {MAX_DEPTH} "
                           f"deep; expected at most {MAX_DEPTH} levels")
        self._depth += 1
        try:
            return super().compose_node(parent, index)
        finally:
            self._depth -= 1

    def construct_document(self, node: Node) -> Any:
        self._check_keys(node, "")
        return super().construct_document(node)

    def construct_object(self, node: Node, deep: bool = False) -> Any:
        try:
            return super().construct_object(node, deep)
        except (ValueError, OverflowError) as err:  # e.g. 2001-02-30, or a 5000-digit integer
            problem = " ".join(str(err).split(";")[0].split())[:100]
            raise ConstructorError(None, None, f"cannot convert the value: {problem}",
                                   node.start_mark) from None

    def _check_keys(self, node: Node, prefix: str) -> None:
        """No merge keys, and no key twice in a mapping, at every level."""
        if isinstance(node, SequenceNode):
            for i, item in enumerate(node.value):
                self._check_keys(item, f"{prefix.rstrip('.')}[{i}].")
            return
        if not isinstance(node, MappingNode):
            return
        seen: dict[Any, int] = {}
        for key_node, value_node in node.value:
            line = key_node.start_mark.line + 1
            if key_node.tag == "tag:yaml.org,2002:merge":
                raise _Refused(f"line {line}: got a merge key (<<); expected plain keys")
            name = prefix + "?"
            if isinstance(key_node, ScalarNode):  # scalars construct to hashable keys
                key = self.construct_object(key_node)
                name = prefix + _key_text(key)
                if key in seen:
                    first = seen[key]
                    where = f"lines {first} and {line}" if first != line else f"on line {line}"
                    raise _Refused(f"key '{name}': defined twice ({where})")
                seen[key] = line
            self._check_keys(value_node, name + ".")


def read_yaml(path: Path) -> Any:
    """The parsed content of the YAML file ``path`` (see the module's rules): a fresh object
    each call (a text read before is not parsed again: the parse is most of a params load).

    Raises ReadError with one line starting with ``path``.
    """
    text = _decode(path, _read_bytes(path))
    try:
        return copy.deepcopy(_parsed(text))
    except _Refused as err:
        raise ReadError(f"{path}: {err}") from None
    except yaml.YAMLError as err:
        mark = getattr(err, "problem_mark", None)
        where = f" at line {mark.line + 1}" if mark else ""
        problem = getattr(err, "problem", None) or str(err).splitlines()[0]
        problem = " ".join(str(problem).split())
        raise ReadError(f"{path}: not valid YAML{where}: {problem}") from None


@functools.lru_cache(maxsize=64)
def _parsed(text: str) -> Any:
    """The content of the YAML ``text`` (never handed out: ``read_yaml`` copies it). Raises
    _Refused or yaml.YAMLError (an error is not cached)."""
    loader = _StrictLoader(text)  # checks the characters already
    try:
        return loader.get_single_data()
    finally:
        loader.dispose()

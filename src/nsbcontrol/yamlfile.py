"""Every YAML the project reads: safe_load guarded against expanding aliases, deep nesting, duplicate keys.

``yaml.safe_load`` builds any document it is given: a few hundred bytes of nested aliases expand
to millions of nodes (and a walk over them hangs), a duplicated key silently keeps the last value,
and deep nesting ends in a RecursionError. :func:`load_yaml` composes the document once, measures
it (its size with every alias expanded, its depth, its keys), refuses what a mission or a robots
file never needs with one :class:`~nsbcontrol.errors.MissionError` naming the file and line, and
only then constructs the data. It also returns each key path's line, for error messages.

Numbers are read as YAML 1.2 writes them: PyYAML's YAML 1.1 takes ``1e-3`` and ``1.0e12`` (no dot,
or no exponent sign) for text, which the schema, strict about numbers, would refuse. A file is
read only when it is a regular file of at most :data:`MAX_BYTES` of text.
"""

from __future__ import annotations

import os
import re
import stat
from pathlib import Path
from typing import Any

import yaml

from .errors import MissionError

Loc = tuple[str | int, ...]

#: Nodes the document may have with every alias expanded (a large mission has a few thousand).
MAX_NODES = 200_000
#: Nesting depth of mappings and sequences.
MAX_DEPTH = 64
#: The largest file read, bytes (a mission of 10 000 robots with explicit poses is about 1 MB).
MAX_BYTES = 16 * 2**20


class Loader(yaml.SafeLoader):
    """``yaml.SafeLoader`` that reads YAML 1.2 numbers (``1e-3``, ``1e12``) as floats."""


Loader.yaml_implicit_resolvers = {k: list(v) for k, v in yaml.SafeLoader.yaml_implicit_resolvers.items()}
Loader.add_implicit_resolver(
    "tag:yaml.org,2002:float",
    re.compile(r"^[-+]?(?:[0-9][0-9_]*(?:\.[0-9_]*)?|\.[0-9_]+)[eE][-+]?[0-9]+$"),
    list("-+0123456789."))


def read_text(path: str | os.PathLike[str]) -> str:
    """A YAML file's text; a missing, unreadable, special (a FIFO, a device, a folder), too large
    or binary file is a MissionError naming it."""
    p = Path(path)
    try:
        info = p.stat()
    except FileNotFoundError:
        raise MissionError("no such file", str(p)) from None
    except (OSError, ValueError) as exc:
        raise MissionError(f"cannot read the file ({exc})", str(p)) from None
    if not stat.S_ISREG(info.st_mode):
        what = ("a folder" if stat.S_ISDIR(info.st_mode) else "a pipe" if stat.S_ISFIFO(info.st_mode)
                else "a device" if stat.S_ISCHR(info.st_mode) or stat.S_ISBLK(info.st_mode) else "a socket")
        raise MissionError(f"is {what}, not a file", str(p))
    if info.st_size > MAX_BYTES:
        raise MissionError(f"{info.st_size / 2**20:.1f} MiB; a mission file is at most "
                           f"{MAX_BYTES // 2**20} MiB", str(p))
    try:
        with p.open("rb") as f:
            raw = f.read(MAX_BYTES + 1)
    except OSError as exc:
        raise MissionError(f"cannot read the file ({exc.strerror or exc})", str(p)) from None
    if len(raw) > MAX_BYTES:
        raise MissionError(f"more than {MAX_BYTES // 2**20} MiB; a mission file is at most that", str(p))
    if b"\0" in raw:
        raise MissionError("holds NUL bytes: not a text (YAML) file", str(p))
    try:
        return raw.decode("utf-8")
    except UnicodeDecodeError as exc:
        raise MissionError(f"is not UTF-8 text (byte {exc.start})", str(p)) from None


def line_of(lines: dict[Loc, int], loc: Loc) -> int | None:
    """The line of ``loc``, or of its nearest enclosing key that has one (None if none has)."""
    for k in range(len(loc), -1, -1):
        if loc[:k] in lines:
            return lines[loc[:k]]
    return None


def load_yaml(text: str, source: str) -> tuple[Any, dict[Loc, int]]:
    """The data of the YAML ``text`` (from ``source``, for messages) and each key path's 1-based line."""
    try:
        loader = Loader(text)
    except yaml.YAMLError as exc:           # a character YAML cannot hold, found on reading it in
        raise MissionError(f"not valid YAML: {getattr(exc, 'reason', None) or exc}", source) from None
    try:
        try:
            root = loader.get_single_node()
        except yaml.YAMLError as exc:
            mark = getattr(exc, "problem_mark", None)
            problem = getattr(exc, "problem", None) or str(exc)
            raise MissionError(f"not valid YAML: {problem}", source,
                               mark.line + 1 if mark is not None else None) from None
        except RecursionError:
            raise MissionError(f"nested deeper than {MAX_DEPTH} levels", source) from None
        if root is None:
            return None, {}
        lines = _measure(root, source)
        try:
            return loader.construct_document(root), lines
        except yaml.YAMLError as exc:
            mark = getattr(exc, "problem_mark", None)
            raise MissionError(f"not valid YAML: {getattr(exc, 'problem', None) or exc}", source,
                               mark.line + 1 if mark is not None else None) from None
    finally:
        loader.dispose()


def _measure(root: yaml.Node, source: str) -> dict[Loc, int]:
    """Check size, depth, recursion and duplicate keys; map key paths to lines (an aliased node's
    paths are mapped once, at its first use)."""
    sizes: dict[int, int] = {}
    open_: set[int] = set()
    lines: dict[Loc, int] = {}

    def walk(node: yaml.Node, path: Loc, depth: int, first: bool) -> int:
        key = id(node)
        if key in open_:
            raise MissionError("an alias refers to a node that contains it", source, node.start_mark.line + 1)
        if depth > MAX_DEPTH:
            raise MissionError(f"nested deeper than {MAX_DEPTH} levels", source, node.start_mark.line + 1)
        seen = key in sizes
        if seen and not first:
            return sizes[key]
        if first:
            lines.setdefault(path, node.start_mark.line + 1)
        size = 1
        open_.add(key)
        if isinstance(node, yaml.MappingNode):
            names: dict[object, int] = {}
            for k, v in node.value:
                name = k.value if isinstance(k, yaml.ScalarNode) else id(k)
                if name in names:
                    raise MissionError(f"the key {name!r} appears twice (also on line {names[name]})",
                                       source, k.start_mark.line + 1)
                names[name] = k.start_mark.line + 1
                child = (*path, str(k.value))
                if first:
                    lines[child] = k.start_mark.line + 1
                size += walk(v, child, depth + 1, first and not seen)
        elif isinstance(node, yaml.SequenceNode):
            for i, item in enumerate(node.value):
                size += walk(item, (*path, i), depth + 1, first and not seen)
        open_.discard(key)
        sizes[key] = size
        if size > MAX_NODES:
            raise MissionError(f"expands to more than {MAX_NODES} nodes (aliases that multiply)",
                               source, node.start_mark.line + 1)
        return size

    walk(root, (), 0, True)
    return lines

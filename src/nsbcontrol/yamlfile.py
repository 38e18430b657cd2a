"""Every YAML the project reads: safe_load guarded against expanding aliases, deep nesting, duplicate keys.

``yaml.safe_load`` builds any document it is given: a few hundred bytes of nested aliases expand
to millions of nodes (and a walk over them hangs), a duplicated key silently keeps the last value,
and deep nesting ends in a RecursionError. :func:`load_yaml` composes the document once, measures
it (its size with every alias expanded, its depth, its keys), refuses what a mission or a robots
file never needs with one :class:`~nsbcontrol.errors.MissionError` naming the file and line, and
only then constructs the data. It also returns each key path's line, for error messages.
"""

from __future__ import annotations

import os
from pathlib import Path
from typing import Any

import yaml

from .errors import MissionError

Loc = tuple[str | int, ...]

#: Nodes the document may have with every alias expanded (a large mission has a few thousand).
MAX_NODES = 200_000
#: Nesting depth of mappings and sequences.
MAX_DEPTH = 64


def read_text(path: str | os.PathLike[str]) -> str:
    """A YAML file's text; a missing or unreadable file is a MissionError naming it."""
    p = Path(path)
    try:
        return p.read_text(encoding="utf-8")
    except FileNotFoundError:
        raise MissionError("no such file", str(p)) from None
    except (OSError, UnicodeDecodeError) as exc:
        raise MissionError(f"cannot read the file ({exc})", str(p)) from None


def line_of(lines: dict[Loc, int], loc: Loc) -> int | None:
    """The line of ``loc``, or of its nearest enclosing key that has one (None if none has)."""
    for k in range(len(loc), -1, -1):
        if loc[:k] in lines:
            return lines[loc[:k]]
    return None


def load_yaml(text: str, source: str) -> tuple[Any, dict[Loc, int]]:
    """The data of the YAML ``text`` (from ``source``, for messages) and each key path's 1-based line."""
    loader = yaml.SafeLoader(text)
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

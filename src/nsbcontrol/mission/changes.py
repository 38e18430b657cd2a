"""Changes to a mission as dotted paths into its file: ``--set PATH=VALUE`` and
:meth:`Mission.with_changes <nsbcontrol.mission.Mission.with_changes>`.

A path walks the mission as written in its file: mapping keys and list indices
(``tasks.0.obstacle_avoidance.activation``, ``timing.control_period``, ``robots.count``).
"""

from __future__ import annotations

import copy
from dataclasses import dataclass
from typing import Any

from ..errors import MissionError
from ..yamlfile import load_yaml


@dataclass(frozen=True)
class Setting:
    """One ``--set`` option: a dotted path and the values it takes."""

    path: str
    values: tuple[Any, ...]

    @property
    def keys(self) -> list[str | int]:
        return [int(k) if k.lstrip("-").isdigit() else k for k in self.path.split(".")]


def parse_set(option: str) -> Setting:
    """``PATH=V1,V2,…`` → a :class:`Setting` (values read as YAML; brackets keep commas inside)."""
    path, sep, text = option.partition("=")
    path = path.strip()
    if not sep or not path or not text.strip():
        raise MissionError(f"expected PATH=VALUE[,VALUE…], got {option!r}", "--set")
    if not path.isprintable():
        raise MissionError(f"expected a dotted path of printable characters, got {path!r}", "--set")
    if any(not part for part in path.split(".")):
        raise MissionError("expected a dotted path such as timing.control_period", f"--set {path}")
    try:
        parsed, _ = load_yaml(f"[{text}]", f"--set {path}")     # the guards and numbers of files
    except MissionError as exc:
        raise MissionError(f"cannot read the values {text!r}: {exc.message}", f"--set {path}") from None
    return Setting(path, tuple(parsed))


def apply(data: dict[str, Any], setting_values: list[tuple[Setting, Any]]) -> dict[str, Any]:
    """A copy of the mission data with each path set to its value."""
    out = copy.deepcopy(data)
    for setting, value in setting_values:
        node: Any = out
        keys = setting.keys
        for depth, key in enumerate(keys[:-1]):
            node = _step(node, key, setting.path, keys[:depth + 1])
        last = keys[-1]
        if isinstance(node, list):
            if not isinstance(last, int) or not 0 <= last < len(node):
                raise MissionError(f"no item {last} ({_items(len(node))})", f"--set {setting.path}")
            node[last] = value
        elif isinstance(node, dict):
            node[str(last)] = value
        else:
            raise MissionError(f"{'.'.join(map(str, keys[:-1]))} is a value, not a mapping or list",
                               f"--set {setting.path}")
    return out


def _items(n: int) -> str:
    """How a list's items are numbered, for a message."""
    return "the list is empty" if n == 0 else f"the list has {n}, numbered 0 to {n - 1}"


def _step(node: Any, key: str | int, path: str, where: list[str | int]) -> Any:
    if isinstance(node, list):
        if not isinstance(key, int) or not 0 <= key < len(node):
            raise MissionError(f"no item {key} at {'.'.join(map(str, where[:-1])) or 'the top'} "
                               f"({_items(len(node))})", f"--set {path}")
        return node[key]
    if isinstance(node, dict):
        if str(key) not in node:
            node[str(key)] = {}     # a default the file leaves out (e.g. timing): the schema fills it in
        return node[str(key)]
    raise MissionError(f"{'.'.join(map(str, where[:-1]))} is a value, not a mapping or list", f"--set {path}")

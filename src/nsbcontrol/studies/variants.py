"""Study variants: ``--set PATH=V1,V2,…`` options as dotted paths into a mission file, and their product.

A path walks the mission as written in its file: mapping keys and list indices
(``tasks.0.obstacle_avoidance.activation``, ``timing.control_period``, ``robots.count``). Values are
YAML scalars (``0.06``, ``true``, ``distance``, ``[1, 2]``). Every variant is validated by the
mission schema before anything runs, so a bad path or value is one message naming the option.
"""

from __future__ import annotations

import copy
import itertools
from dataclasses import dataclass
from typing import Any

import yaml

from ..errors import MissionError
from ..mission import Mission, parse_mission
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


@dataclass(frozen=True)
class Variant:
    """One combination of the settings: its index, the (path, value) pairs and the validated mission."""

    index: int
    values: tuple[tuple[str, Any], ...]
    mission: Mission

    def label(self) -> str:
        """``key=value, …`` with each path's last key, or the whole path where last keys repeat."""
        last = [p.rsplit(".", 1)[-1] for p, _ in self.values]
        names = [k if last.count(k) == 1 else p for k, (p, _) in zip(last, self.values, strict=True)]
        return ", ".join(f"{k}={v}" for k, (_, v) in zip(names, self.values, strict=True)) or "base"

    def set_options(self) -> list[str]:
        """The ``--set PATH=VALUE`` options that give this variant (for ``nsb run``)."""
        return [f"--set {p}={yaml.safe_dump(v, default_flow_style=True).strip().removesuffix('...').strip()}"
                for p, v in self.values]


def variants(base: Mission, settings: list[Setting]) -> list[Variant]:
    """The Cartesian product of ``settings`` on ``base``, each validated (first problem raised,
    naming the option and the field)."""
    seen: set[str] = set()
    for s in settings:
        if s.path in seen:
            raise MissionError("given twice: give all its values in one --set PATH=V1,V2,…",
                               f"--set {s.path}")
        seen.add(s.path)
    data = base.model_dump(mode="json", exclude_none=True)
    out = []
    for k, combo in enumerate(itertools.product(*(s.values for s in settings))):
        pairs = list(zip(settings, combo, strict=True))
        mission = parse_mission(apply(data, pairs), source="--set " + ", ".join(
            f"{s.path}={v}" for s, v in pairs))
        out.append(Variant(k, tuple((s.path, v) for s, v in pairs), mission))
    return out

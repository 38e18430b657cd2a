"""Study variants: ``--set PATH=V1,V2,…`` options as dotted paths into a mission file, and their product.

A path walks the mission as written in its file: mapping keys and list indices
(``tasks.0.obstacle_avoidance.activation``, ``timing.control_period``, ``robots.count``). Values are
YAML scalars (``0.06``, ``true``, ``distance``, ``[1, 2]``). Every variant is validated by the
mission schema before anything runs, so a bad path or value is one message naming the option.
"""

from __future__ import annotations

import itertools
from dataclasses import dataclass
from typing import Any

import yaml

from ..errors import MissionError
from ..mission import Mission, parse_mission
from ..mission.changes import Setting, apply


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

"""Read and write mission files: guarded YAML checked by the schema; errors give file, line, field."""

from __future__ import annotations

import os
from pathlib import Path
from typing import Any

import yaml
from pydantic import ValidationError

from ..errors import MissionError, NSBError
from ..registry import load_plugin
from ..spec import Loc, describe_error
from ..yamlfile import load_yaml
from .schema import Mission


def _lines(text: str | None) -> dict[Loc, int]:
    """Map each key path of a YAML document to its 1-based line (empty if it cannot be read)."""
    if text is None:
        return {}
    try:
        return load_yaml(text, "mission")[1]
    except MissionError:
        return {}


def _dotted(loc: Loc) -> str:
    out = ""
    for p in loc:
        out += f"[{p}]" if isinstance(p, int) else (f".{p}" if out else str(p))
    return out


def parse_mission(data: Any, source: str = "mission", text: str | None = None) -> Mission:
    """Validate a mission given as plain data; errors raise MissionError naming source, line, field."""
    if not isinstance(data, dict):
        raise MissionError("expected a mapping of mission fields at the top level, got "
                           f"{type(data).__name__}", source, 1)
    data = _load_plugins(data, source, text)
    try:
        return Mission.model_validate(data)
    except ValidationError as exc:
        loc, msg = describe_error(exc.errors()[0], Mission)
        lines = _lines(text)
        line = None
        for k in range(len(loc), -1, -1):
            if loc[:k] in lines:
                line = lines[loc[:k]]
                break
        raise MissionError(msg, source, line, _dotted(loc) or None) from None


def _load_plugins(data: dict[str, Any], source: str, text: str | None) -> dict[str, Any]:
    """Import the mission's ``plugins`` before its tasks are validated; a relative ``.py`` path is
    taken from the mission file's folder (and written back absolute, so a resolved copy of the
    mission elsewhere still finds it)."""
    plugins = data.get("plugins")
    if plugins is None:
        return data
    line = _lines(text).get(("plugins",))
    if not isinstance(plugins, list) or not all(isinstance(p, str) for p in plugins):
        raise MissionError("expected a list of plug-ins (.py files or module names)", source, line, "plugins")
    base = Path(source).parent if Path(source).is_file() else Path.cwd()
    resolved = [str((base / p).resolve()) if p.endswith(".py") and not Path(p).is_absolute() else p
                for p in plugins]
    for k, ref in enumerate(resolved):
        try:
            load_plugin(ref)
        except NSBError as exc:
            raise MissionError(str(exc), source, line, f"plugins[{k}]") from None
    return {**data, "plugins": resolved}


def load_mission(path: str | os.PathLike[str]) -> Mission:
    """Read a mission YAML file (``yaml.safe_load``) and validate it."""
    p = Path(path)
    try:
        text = p.read_text(encoding="utf-8")
    except FileNotFoundError:
        raise MissionError("no such file", str(p)) from None
    except (OSError, UnicodeDecodeError) as exc:
        raise MissionError(f"cannot read the file ({exc})", str(p)) from None
    return loads_mission(text, str(p))


def loads_mission(text: str, source: str = "mission") -> Mission:
    """Validate a mission given as YAML text (read by :func:`~nsbcontrol.yamlfile.load_yaml`:
    safe_load, refusing expanding aliases, deep nesting and duplicate keys)."""
    return parse_mission(load_yaml(text, source)[0], source, text)


def dump_mission(mission: Mission, header: str = "") -> str:
    """The mission as YAML, every default filled in (the resolved mission)."""
    data = mission.model_dump(mode="json", exclude_none=True)
    body = yaml.safe_dump(data, sort_keys=False, default_flow_style=None, width=100)
    return (header if header.endswith("\n") or not header else header + "\n") + body

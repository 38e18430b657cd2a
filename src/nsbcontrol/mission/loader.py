"""Read and write mission files: YAML (safe_load) checked by the schema; errors give file, line, field."""

from __future__ import annotations

import os
from pathlib import Path
from typing import Any

import yaml
from pydantic import ValidationError

from ..errors import MissionError, NSBError
from ..registry import load_plugin
from ..spec import Loc, describe_error
from .schema import Mission


def _lines(text: str) -> dict[Loc, int]:
    """Map each key path of a YAML document to its 1-based line."""
    try:
        root = yaml.compose(text, Loader=yaml.SafeLoader)
    except yaml.YAMLError:
        return {}
    out: dict[Loc, int] = {}

    def walk(node: yaml.Node | None, path: Loc) -> None:
        if node is None:
            return
        out.setdefault(path, node.start_mark.line + 1)
        if isinstance(node, yaml.MappingNode):
            for key, value in node.value:
                out[(*path, str(key.value))] = key.start_mark.line + 1
                walk(value, (*path, str(key.value)))
        elif isinstance(node, yaml.SequenceNode):
            for i, item in enumerate(node.value):
                walk(item, (*path, i))

    walk(root, ())
    return out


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
        lines = _lines(text) if text is not None else {}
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
    line = _lines(text).get(("plugins",)) if text is not None else None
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
    """Validate a mission given as YAML text."""
    try:
        data = yaml.safe_load(text)
    except yaml.YAMLError as exc:
        mark = getattr(exc, "problem_mark", None)
        problem = getattr(exc, "problem", None) or str(exc)
        raise MissionError(f"not valid YAML: {problem}", source,
                           mark.line + 1 if mark is not None else None) from None
    return parse_mission(data, source, text)


def dump_mission(mission: Mission, header: str = "") -> str:
    """The mission as YAML, every default filled in (the resolved mission)."""
    data = mission.model_dump(mode="json", exclude_none=True)
    body = yaml.safe_dump(data, sort_keys=False, default_flow_style=None, width=100)
    return (header if header.endswith("\n") or not header else header + "\n") + body

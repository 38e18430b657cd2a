"""Read and write mission files: guarded YAML checked by the schema; errors give file, line, field."""

from __future__ import annotations

import os
from pathlib import Path
from typing import Any

import yaml

from ..errors import MissionError, NSBError
from ..registry import load_plugin
from ..spec import Loc
from ..yamlfile import load_yaml, read_text
from .schema import Mission
from .shipped import example_names, example_text


def parse_mission(data: Any, source: str = "mission", lines: dict[Loc, int] | None = None) -> Mission:
    """Validate a mission given as plain data; errors raise MissionError naming source, field and,
    with the ``lines`` of its YAML (:func:`~nsbcontrol.yamlfile.load_yaml`), the line."""
    lines = lines or {}
    if not isinstance(data, dict):
        raise MissionError("expected a mapping of mission fields at the top level, got "
                           f"{type(data).__name__}", source, 1)
    return Mission.validated(_load_plugins(data, source, lines), source, lines)


def _load_plugins(data: dict[str, Any], source: str, lines: dict[Loc, int]) -> dict[str, Any]:
    """Import the mission's ``plugins`` before its tasks are validated; a relative ``.py`` path is
    taken from the mission file's folder (and written back absolute, so a resolved copy of the
    mission elsewhere still finds it)."""
    plugins = data.get("plugins")
    if plugins is None:
        return data
    line = lines.get(("plugins",))
    if not isinstance(plugins, list) or not all(isinstance(p, str) for p in plugins):
        raise MissionError("expected a list of plug-ins (.py files or module names)", source, line, "plugins")
    base = Path(source).parent if _is_file(source) else Path.cwd()
    resolved = [str((base / p).resolve()) if p.endswith(".py") and not Path(p).is_absolute() else p
                for p in plugins]
    for k, ref in enumerate(resolved):
        try:
            load_plugin(ref)
        except NSBError as exc:
            raise MissionError(str(exc), source, line, f"plugins[{k}]") from None
    return {**data, "plugins": resolved}


def _is_file(source: str) -> bool:
    """Whether ``source`` (a file name, or a description such as ``--set …``) names a file."""
    try:
        return Path(source).is_file()
    except (OSError, ValueError):       # too long for a file name, or a NUL in it
        return False


def load_mission(path: str | os.PathLike[str]) -> Mission:
    """Read a mission YAML file (``yaml.safe_load``) and validate it; a name with no suffix that
    is not a file here is a shipped mission's (``load_mission("paper")``, see ``nsb examples``)."""
    if not isinstance(path, str | os.PathLike):
        raise MissionError(f"expected the path of a mission file, got {type(path).__name__} {path!r:.40}")
    name = os.fspath(path)
    if isinstance(name, str) and name and not Path(name).suffix and "/" not in name and not _is_file(name):
        if name in example_names():
            return load_example(name)
        import difflib

        hint = difflib.get_close_matches(name, example_names(), n=1)
        if hint:
            raise MissionError(f"no such file, nor a shipped mission; did you mean {hint[0]!r}?", name)
    return loads_mission(read_text(path), str(path))


def load_example(name: str) -> Mission:
    """A shipped mission, validated."""
    return loads_mission(example_text(name), f"<example {name}>")


def loads_mission(text: str, source: str = "mission") -> Mission:
    """Validate a mission given as YAML text (read by :func:`~nsbcontrol.yamlfile.load_yaml`:
    safe_load, refusing expanding aliases, deep nesting and duplicate keys)."""
    if not isinstance(text, str):
        raise MissionError(f"expected the YAML text of a mission, got {type(text).__name__}", source)
    data, lines = load_yaml(text, source)
    return parse_mission(data, source, lines)


def dump_mission(mission: Mission, header: str = "") -> str:
    """The mission as YAML, every default filled in (the resolved mission)."""
    data = mission.model_dump(mode="json", exclude_none=True)
    body = yaml.safe_dump(data, sort_keys=False, default_flow_style=None, width=100)
    return (header if header.endswith("\n") or not header else header + "\n") + body

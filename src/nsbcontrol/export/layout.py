"""A Foxglove layout for a run's topics: the scene from above, the task errors, the commands, the events.

``foxglove_layout.json`` (Foxglove: Layouts, Import from file) arranges the topics of
:mod:`~nsbcontrol.export.scene`, the same in ``log.mcap`` and in the ``--foxglove`` stream: a 3D
panel looking down on the ``world`` frame, a plot of every task's error, a plot of the robots'
forward speeds (robots 1…n; none for a large team) and the ``/rosout`` log of phases and verdict.
Written as the JSON Foxglove's own layout builder (``foxglove.layouts``) writes, without needing it.

``python -m nsbcontrol.export.layout [MISSION]`` prints the layout of a mission's run (the paper's
by default): ``docs/foxglove_layout.json`` is the paper's.
"""

from __future__ import annotations

import json
import sys
from pathlib import Path
from typing import Any

from ..files import write_atomic
from ..run.folder import RunData
from .scene import Scene


def _panel(kind: str, title: str, config: dict[str, Any]) -> dict[str, Any]:
    return {"type": "panel", "panelType": kind, "config": config, "title": title, "version": 1}


def _split(direction: str, items: list[tuple[float, dict[str, Any]]]) -> dict[str, Any]:
    return {"type": "split", "direction": direction,
            "items": [{"proportion": p, "content": c} for p, c in items]}


def layout(scene: Scene) -> dict[str, Any]:
    """The layout (a dict, as Foxglove's JSON) for ``scene``'s topics."""
    three_d = _panel("ThreeDee", "scene (world frame, from above)", {
        "cameraState": {"perspective": False, "phi": 0.0, "distance": 4.0},
        "followTf": "world",
        "topics": {t: {"visible": True} for t in ("/scene/obstacles", "/scene/robots", "/scene/targets")}})
    errors = _panel("Plot", "task errors (m)", {
        "paths": [{"label": name, "value": f"/task_errors/{name}.data"} for name in scene.tasks],
        "showLegend": True})
    column: list[tuple[float, dict[str, Any]]] = [(1.0, errors)]
    if not scene.team:
        column.append((1.0, _panel("Plot", "forward speed v (m/s)", {
            "paths": [{"label": f"robot {i + 1}", "value": f"/robot{i + 1}/cmd_vel.linear.x"}
                      for i in range(scene.n)], "showLegend": True})))
    column.append((0.6, _panel("Log", "phases and verdict", {"topicToRender": "/rosout"})))
    return {"version": 1, "content": _split("row", [(2.0, three_d), (1.0, _split("column", column))])}


def layout_json(scene: Scene) -> str:
    return json.dumps(layout(scene), indent=1) + "\n"


def write_layout(run: RunData, path: Path | None = None) -> Path:
    """Write ``foxglove_layout.json`` for a run folder's topics (atomically); returns its path."""
    path = run.folder / "foxglove_layout.json" if path is None else path
    write_atomic(path, layout_json(Scene.of(run)).encode())
    return path


def main(argv: list[str]) -> int:
    from ..mission import load_example, load_mission
    from ..mission.build import resolve_layout, run_streams

    name = argv[0] if argv else "paper"
    m = load_mission(name) if name.endswith((".yaml", ".yml")) else load_example(name)
    sys.stdout.write(layout_json(Scene.of_mission(resolve_layout(m, run_streams(m, None)[0]))))
    return 0


if __name__ == "__main__":
    raise SystemExit(main(sys.argv[1:]))

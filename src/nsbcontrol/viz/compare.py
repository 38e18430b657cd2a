"""Several runs side by side: their metrics in a table and their errors over time in one figure."""

from __future__ import annotations

from pathlib import Path
from typing import Any

import numpy as np

from ..run.folder import RunData
from .figures import new_figure, place, save_figure


def metrics_row(run: RunData) -> dict[str, Any]:
    s = run.summary
    row: dict[str, Any] = {"run": run.folder.name, "seed": run.mission.seed}
    for k, ph in enumerate(s.phases):
        row[f"settling {k} (s)"] = ph.settling_time
    mr, mc = s.min_robot_distance, s.min_obstacle_clearance
    row["min distance (m)"] = None if mr is None else mr.value
    row["min clearance (m)"] = None if mc is None else mc.value
    row["contacts"] = s.contacts.count
    row["intrusions"] = s.intrusions.count
    row["stalls"] = s.stalls.count
    row.update({f"final {name} (m)": err for name, err in s.final_errors.items()})
    return row


def compare(folders: list[Path], out: Path) -> tuple[list[dict[str, Any]], list[Path]]:
    """Load the runs, draw compare.png/.svg into ``out``; return the metric rows and the files."""
    runs = [RunData.load(f) for f in folders]
    rows = [metrics_row(r) for r in runs]
    fig, axes = new_figure(2, 1, figsize=(8, 6), sharex=True)
    for r in runs:
        axes[0].plot(r.t, np.nanmax(r.formation_error, axis=1), lw=1, label=r.folder.name)
        bary = np.linalg.norm(r.barycenter() - r.barycenter_target, axis=1)
        axes[1].plot(r.t, bary, lw=1, label=r.folder.name)
    axes[0].set_ylabel("max ‖σ̃_f,i‖ (m)")
    axes[1].set_ylabel("‖σ̃_b‖ (m)")
    axes[1].set_xlabel("t (s)")
    for ax in axes:
        ax.grid(alpha=0.3)
        ax.set_yscale("symlog", linthresh=0.01)
    axes[0].legend(fontsize=7)
    fig.suptitle("runs compared: formation and barycenter errors")
    place(fig, top=0.5, hgap=0.2)
    out.mkdir(parents=True, exist_ok=True)
    return rows, save_figure(fig, out, "compare")

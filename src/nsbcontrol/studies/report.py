"""A study's plots (PNG, SVG) and study.html: success per variant, ECDFs, contact depths, failure places."""

from __future__ import annotations

import base64
import html
from collections.abc import Callable
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np
from matplotlib.figure import Figure

from ..files import write_atomic
from ..mission import Mission, dump_mission
from ..mission.build import build_model, build_obstacles
from ..viz.figures import arena_of, new_figure, save_figure
from .stats import rate_text

if TYPE_CHECKING:
    import pandas as pd

    from . import StudyResult


def _variants(result: StudyResult) -> list[tuple[str, pd.DataFrame]]:
    t = result.table
    return [(v.label(), t[t["variant"] == v.index]) for v in result.variants]


def _column(rows: pd.DataFrame, name: str) -> np.ndarray:
    """A metric's values as floats (NaN where missing); none when no run has it (every run of
    the study raised)."""
    return rows[name].to_numpy(dtype=float, na_value=np.nan) if name in rows else np.zeros(0)


def _ecdf(ax: Any, values: np.ndarray, label: str) -> None:
    v = np.sort(np.asarray(values, dtype=float)[np.isfinite(np.asarray(values, dtype=float))])
    if v.size:
        ax.step(v, np.arange(1, v.size + 1) / v.size, where="post", label=f"{label} (n = {v.size})", lw=1.2)


def fig_success(result: StudyResult, mission: Mission) -> Figure:
    """Success rate per variant with its 95 % Wilson interval."""
    stats = result.stats
    fig, ax = new_figure(figsize=(7.5, 1.2 + 0.45 * len(stats)))
    rates = np.array([s["success_rate"] or 0.0 for s in stats])
    lo = np.array([s["interval_95"][0] for s in stats])
    hi = np.array([s["interval_95"][1] for s in stats])
    y = np.arange(len(stats))
    err = np.maximum(0.0, [(rates - lo) * 100, (hi - rates) * 100])     # rounding can give −1e−17
    ax.errorbar(rates * 100, y, xerr=err, fmt="o", color="k", capsize=4)
    for k, s in enumerate(stats):
        ax.annotate(f"{s['successes']}/{s['runs']}", (rates[k] * 100, k), textcoords="offset points",
                    xytext=(0, 7), ha="center", fontsize=7)
    ax.set_yticks(y)
    ax.set_yticklabels([s["label"] for s in stats], fontsize=7)
    ax.set_ylim(-0.7, len(stats) - 0.3)
    ax.set_xlim(0, 104)
    ax.set_xlabel("success rate (%), 95 % Wilson interval")
    ax.grid(alpha=0.3, axis="x")
    ax.set_title(f"{mission.name}: success per variant ({len(result.seeds)} seeds each)")
    fig.tight_layout()
    return fig


def fig_ecdfs(result: StudyResult, mission: Mission) -> Figure:
    """ECDFs of the settling times, the minimum robot–robot distance and the obstacle clearance."""
    fig, axes = new_figure(2, 2, figsize=(9, 6.4))
    ax = axes.ravel()
    r = build_model(mission.robots).body_radius
    phases = sorted(c for c in result.table.columns if c.endswith("_settling_time"))
    for label, rows in _variants(result):
        for k, col in enumerate(phases[:2]):
            _ecdf(ax[k], _column(rows, col), label)
        _ecdf(ax[2], _column(rows, "min_robot_distance"), label)
        _ecdf(ax[3], _column(rows, "min_obstacle_clearance"), label)
    for k in range(min(2, len(phases))):
        ax[k].set_xlabel(f"phase {k}: settling time (s)")
    ax[2].axvline(2 * r, color="tab:red", lw=1, label="contact (2 r)")
    ax[2].set_xlabel("min robot–robot centre distance (m)")
    ax[3].axvline(0.0, color="tab:red", lw=1, label="contact")
    ax[3].set_xlabel("min obstacle clearance (m)")
    for a in ax:
        a.set_ylabel("fraction of runs")
        a.grid(alpha=0.3)
        a.set_ylim(0, 1.02)
    ax[2].legend(fontsize=6)
    fig.suptitle("distributions over the runs (runs that never settled are left out of the settling ECDFs)")
    fig.tight_layout()
    return fig


def fig_contacts(result: StudyResult, mission: Mission) -> Figure:
    """The depth of the deepest contact of every run that had one."""
    fig, ax = new_figure(figsize=(7.5, 3.4))
    for label, rows in _variants(result):
        depth = _column(rows, "contact_depth")[np.nan_to_num(_column(rows, "contacts")) > 0] * 100
        _ecdf(ax, depth, label)
    ax.set_xlabel("deepest contact of a run (cm)")
    ax.set_ylabel("fraction of contact runs")
    ax.grid(alpha=0.3)
    if ax.get_legend_handles_labels()[0]:
        ax.legend(fontsize=7)
    else:
        ax.text(0.5, 0.5, "no contact in any run", ha="center", va="center", transform=ax.transAxes)
    ax.set_title("contact depth")
    fig.tight_layout()
    return fig


def fig_failures(result: StudyResult, mission: Mission) -> Figure:
    """Where runs fail: the robots of a run's first contact where they touched (red), the robots
    that did not reach their targets where they ended (orange), over the arena."""
    fig, ax = new_figure(figsize=(7, 6))
    t = result.table
    obstacles = build_obstacles(mission)
    clear = mission.clearance()
    d = None if clear is None else float(clear.distance)
    pts = [ob.bounds() for ob in obstacles]
    for kind, color in (("contact", "tab:red"), ("not in time", "tab:orange")):
        rows = t[~t["success"] & t["reason"].str.contains(kind if kind == "contact" else "not reached|late",
                                                          regex=True, na=False)]
        if kind != "contact":
            rows = rows[~rows["reason"].str.contains("contact", na=False)]
        xs = [x for v in rows.get("fail_x", []) if v is not None for x in v]
        ys = [y for v in rows.get("fail_y", []) if v is not None for y in v]
        if xs:
            ax.scatter(xs, ys, s=8, color=color, alpha=0.5, label=f"{kind} ({len(rows)} runs)")
            pts.append(np.column_stack([xs, ys]))
    allp = np.vstack(pts) if pts else np.zeros((1, 2))
    lo, hi = allp.min(axis=0) - 0.25, allp.max(axis=0) + 0.25
    bounds = (float(lo[0]), float(hi[0]), float(lo[1]), float(hi[1]))
    arena_of(ax, obstacles, d, bounds)
    if ax.get_legend_handles_labels()[0]:
        ax.legend(fontsize=7, loc="upper right")
    ax.set_title("where runs fail")
    fig.tight_layout()
    return fig


#: File stem → figure, in report order.
STUDY_FIGURES: dict[str, Callable[[StudyResult, Mission], Figure]] = {
    "study_success": fig_success, "study_ecdfs": fig_ecdfs, "study_contacts": fig_contacts,
    "study_failures": fig_failures,
}


def write_study_report(result: StudyResult, mission: Mission) -> list[Path]:
    """The plots (PNG, SVG) and study.html into the study's folder; returns the files."""
    folder = result.out
    assert folder is not None     # the study wrote its folder first
    written = []
    images = []
    failed = not result.table["success"].astype(bool).all()
    for stem, make in STUDY_FIGURES.items():
        if stem == "study_failures" and not failed:      # no empty plot: say so instead
            for ext in ("png", "svg"):
                (folder / f"{stem}.{ext}").unlink(missing_ok=True)
            images.append("<p id='no-failures'>No run failed: nothing to place on the arena.</p>")
            continue
        written += save_figure(make(result, mission), folder, stem)
        data = base64.b64encode((folder / f"{stem}.png").read_bytes()).decode("ascii")
        images.append(f'<figure><img alt="{stem}" src="data:image/png;base64,{data}"></figure>')
    rows = "".join(
        f"<tr><td>{html.escape(s['label'])}</td><td>{s['successes']}/{s['runs']}</td>"
        f"<td>{rate_text(s['successes'], s['runs'], s['interval_95'])}</td>"
        f"<td>{s['contact_runs']}</td>"
        f"<td>{s['phase0_not_reached']}</td><td>{s['errors']}</td>"
        f"<td>{_med(s, 'phase0_settling_time')}</td><td>{_med(s, 'min_robot_distance')}</td></tr>"
        for s in result.stats)
    failing = "\n".join(html.escape(c) for c in result.commands[:200]) or "none"
    more = f"\n… and {len(result.commands) - 200} more in failing.txt" if len(result.commands) > 200 else ""
    page = f"""<!DOCTYPE html>
<html lang="en"><head><meta charset="utf-8"><title>{html.escape(mission.name)} — nsbcontrol study</title>
<style>
body {{ font-family: system-ui, sans-serif; margin: 2rem auto; max-width: 1100px; color: #222; }}
table {{ border-collapse: collapse; margin: 0.5rem 0 1.5rem; }}
th, td {{ border: 1px solid #ccc; padding: 0.25rem 0.6rem; text-align: left; }}
th {{ background: #f3f3f3; }} img {{ max-width: 100%; border: 1px solid #eee; }}
pre {{ background: #f7f7f7; padding: 0.8rem; overflow-x: auto; font-size: 0.8rem; }}
</style></head><body>
<h1>{html.escape(mission.name)}: study of {len(result.table)} runs</h1>
<table id="variants"><tr><th>variant</th><th>successes</th><th>rate (95 % interval)</th><th>contact runs</th>
<th>first phase not reached</th><th>errors</th><th>median settling, phase 0 (s)</th>
<th>median min distance (m)</th></tr>{rows}</table>
{"".join(images)}
<h2>Failing runs: the command that reproduces each</h2><pre id="failing">{failing}{more}</pre>
<h2>Base mission</h2><pre>{html.escape(dump_mission(mission))}</pre>
</body></html>
"""
    write_atomic(folder / "study.html", page)
    written.append(folder / "study.html")
    return written


def _med(stats: dict[str, Any], metric: str) -> str:
    m = stats["metrics"].get(metric)
    return "—" if not m or m["median"] is None else f"{m['median']:.3f}"

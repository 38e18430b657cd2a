"""The paper's figures (Figs. 4–7) and the run's safety plots, drawn from a run folder's files."""

from __future__ import annotations

import functools
from collections.abc import Callable, Sequence
from pathlib import Path
from typing import TYPE_CHECKING, Any

import matplotlib
import numpy as np
from matplotlib.axes import Axes
from matplotlib.backends.backend_agg import FigureCanvasAgg
from matplotlib.collections import EllipseCollection, LineCollection
from matplotlib.figure import Figure
from matplotlib.patches import Circle as CirclePatch
from matplotlib.patheffects import Normal, Stroke
from numpy.typing import NDArray

from ..errors import ArgumentError
from ..obstacles import Obstacle
from ..run.folder import LARGE_TEAM, RunData

if TYPE_CHECKING:
    from .helper import FigureHelper

FloatArray = NDArray[np.float64]
DPI = 150
#: What a run's figures are written as by default; ``svg`` adds vector copies (for a paper).
FORMATS: tuple[str, ...] = ("png",)
OBSTACLE_COLOR = "tab:blue"
#: The most paths a large team's Fig. 5 draws (robots evenly spread over the team).
MAX_PATHS = 400


def new_figure(nrows: int = 1, ncols: int = 1, **kwargs: Any) -> tuple[Figure, Any]:
    """A figure with its own Agg canvas: no pyplot, no global backend, no display needed. Made at
    the resolution it is saved at (:data:`DPI`), so that the layout's text measures serve the
    drawing too (at another resolution matplotlib measures every label twice)."""
    squeeze = kwargs.pop("squeeze", True)
    sharex = kwargs.pop("sharex", False)
    kwargs.setdefault("dpi", DPI)
    fig = Figure(**kwargs)
    FigureCanvasAgg(fig)
    return fig, fig.subplots(nrows, ncols, squeeze=squeeze, sharex=sharex)


def place(fig: Figure, left: float = 0.8, right: float = 0.15, bottom: float = 0.58, top: float = 0.38,
          wgap: float = 0.0, hgap: float = 0.0) -> Figure:
    """Lay the panels out by hand: the margins round them and the gaps between them, in inches,
    room for the text each figure kind draws there (``tight_layout`` would measure every label
    once more to find them: a third of the time a run's figures take)."""
    w, h = fig.get_size_inches()
    spec = fig.axes[0].get_subplotspec()
    nrows, ncols = (1, 1) if spec is None else spec.get_gridspec().get_geometry()
    width = (w - left - right - (ncols - 1) * wgap) / ncols
    height = (h - top - bottom - (nrows - 1) * hgap) / nrows
    fig.subplots_adjust(left=left / w, right=1 - right / w, bottom=bottom / h, top=1 - top / h,
                        wspace=wgap / width, hspace=hgap / height)
    return fig


def robot_colors(n: int) -> list[tuple[float, float, float, float]]:
    """One colour per robot, the same in every figure."""
    cmap = matplotlib.colormaps["tab10" if n <= 10 else "turbo"]
    return [cmap(i if n <= 10 else i / max(n - 1, 1)) for i in range(n)]


def data_bounds(run: RunData, margin: float = 0.25) -> tuple[float, float, float, float]:
    """(x_min, x_max, y_min, y_max) around every pose and obstacle of the run, m."""
    pts = [run.pose[..., :2].reshape(-1, 2)] + [ob.bounds() for ob in run.obstacles] + run.regions
    allp = np.vstack(pts)
    lo, hi = allp.min(axis=0) - margin, allp.max(axis=0) + margin
    return float(lo[0]), float(hi[0]), float(lo[1]), float(hi[1])


def draw_obstacle_list(ax: Axes, obstacles: list[Obstacle], d: float | None,
                       bounds: tuple[float, float, float, float]) -> None:
    """Obstacles in blue and, with ``d``, their safety band as a thin blue line."""
    for ob in obstacles:
        o = ob.outline()
        v = o.points
        if o.radius == 0.0:
            ax.plot(*v[0], "o", color=OBSTACLE_COLOR, ms=4)
        elif o.radius is not None:
            ax.add_patch(CirclePatch(tuple(v[0]), o.radius, color=OBSTACLE_COLOR, alpha=0.8))
        elif o.solid:
            ax.fill(v[:, 0], v[:, 1], color=OBSTACLE_COLOR, alpha=0.8)
        else:
            ax.plot(v[:, 0], v[:, 1], color=OBSTACLE_COLOR, lw=3, solid_capstyle="round")
    if d is None or not obstacles:
        return
    ax.contour(*_clearance_grid(tuple(obstacles), bounds), levels=[d], colors=OBSTACLE_COLOR, linewidths=0.7)


def _clearance_grid(obstacles: tuple[Obstacle, ...],
                    bounds: tuple[float, float, float, float]) -> tuple[FloatArray, FloatArray, FloatArray]:
    """The clearance to ``obstacles`` on a 300 × 300 grid over ``bounds``: x, y and clearance
    (300, 300), m; the same grid for every panel of a run (Fig. 4 draws five)."""
    try:
        return _grid_once(obstacles, bounds)
    except TypeError:           # an obstacle that defines __eq__ and no __hash__
        return _grid(obstacles, bounds)


@functools.lru_cache(maxsize=8)
def _grid_once(obstacles: tuple[Obstacle, ...],
               bounds: tuple[float, float, float, float]) -> tuple[FloatArray, FloatArray, FloatArray]:
    return _grid(obstacles, bounds)


def _grid(obstacles: tuple[Obstacle, ...],
          bounds: tuple[float, float, float, float]) -> tuple[FloatArray, FloatArray, FloatArray]:
    x0, x1, y0, y1 = bounds
    gx, gy = np.meshgrid(np.linspace(x0, x1, 300), np.linspace(y0, y1, 300))
    q = np.column_stack([gx.ravel(), gy.ravel()])
    dist = np.min([ob.distance(q).distance for ob in obstacles], axis=0).reshape(gx.shape)
    for a in (gx, gy, dist):
        a.setflags(write=False)         # shared between panels and runs
    return gx, gy, dist


def arena(ax: Axes, run: RunData, bounds: tuple[float, float, float, float]) -> None:
    """An x–y panel in metres, equal aspect, with the run's obstacles and safety bands, and the
    regions its tasks keep the robots in (dashed)."""
    arena_of(ax, run.obstacles, run.safety_distance, bounds)
    for outline in run.regions:
        closed = np.vstack([outline, outline[:1]])
        ax.plot(closed[:, 0], closed[:, 1], color="0.35", lw=1.0, ls="--")


def arena_of(ax: Axes, obstacles: list[Obstacle], d: float | None,
             bounds: tuple[float, float, float, float]) -> None:
    """An x–y panel in metres, equal aspect, with ``obstacles`` and (with ``d``) their safety bands."""
    draw_obstacle_list(ax, obstacles, d, bounds)
    ax.set_xlim(bounds[0], bounds[1])
    ax.set_ylim(bounds[2], bounds[3])
    ax.set_aspect("equal")
    ax.set_xlabel("x (m)")
    ax.set_ylabel("y (m)")
    ax.grid(alpha=0.3)


def _discs(ax: Axes, centres: Any, radius: float, **style: Any) -> None:
    """Discs of one radius (m) at ``centres`` (k, 2), as one collection, a bitmap inside an SVG."""
    discs = EllipseCollection(2 * radius, 2 * radius, 0.0, units="xy", offsets=np.asarray(centres),
                              offset_transform=ax.transData, **style)
    discs.set_rasterized(True)
    ax.add_collection(discs)


def _draw_team(ax: Axes, run: RunData, j: int, colors: list[tuple[float, float, float, float]]) -> None:
    """:func:`draw_robots` for a large team: bodies, headings and rings as three collections."""
    r, d = max(run.model.body_radius, 0.01), run.safety_distance
    pose = run.pose[j]
    if d is not None:
        _discs(ax, run.model.control_points(pose), d / 2, facecolors="none", edgecolors="0.6", linewidths=0.5)
    alpha = np.where(run.failed[j], 0.5, 1.0)
    _discs(ax, pose[:, :2], r, facecolors=[(*c[:3], a) for c, a in zip(colors, alpha, strict=True)],
           linewidths=0)
    tips = pose[:, :2] + 1.3 * r * np.column_stack([np.cos(pose[:, 2]), np.sin(pose[:, 2])])
    segments: Any = np.stack([pose[:, :2], tips], axis=1)
    heads = LineCollection(segments, colors="k", linewidths=0.4)
    heads.set_rasterized(True)
    ax.add_collection(heads)


def draw_robots(ax: Axes, run: RunData, j: int, colors: list[tuple[float, float, float, float]],
                labels: bool = True) -> None:
    """Robots at step j at their true size, numbered from 1 as in the paper, with a grey ring of
    radius d/2 around the point the obstacle task steers (two rings touch at distance d: what the
    task keeps apart; the safe law keeps the bodies apart)."""
    if run.n >= LARGE_TEAM:
        _draw_team(ax, run, j, colors)
        return
    r = run.model.body_radius
    d = run.safety_distance
    points = run.model.control_points(run.pose[j])
    for i in range(run.n):
        x, y, th = run.pose[j, i]
        if d is not None:
            ax.add_patch(CirclePatch(tuple(points[i]), d / 2, fill=False, color="0.6", lw=0.8))
        size = max(r, 0.01)
        ax.add_patch(CirclePatch((x, y), size, color=colors[i], alpha=0.5 if run.failed[j, i] else 1))
        ax.plot([x, x + 1.3 * size * np.cos(th)], [y, y + 1.3 * size * np.sin(th)], color="k", lw=0.8)
        if labels and run.n <= 20:      # beside the body, which is too small to hold a number
            ax.annotate(str(i + 1), (x, y), xytext=(5, 5), textcoords="offset points", fontsize=8,
                        color=colors[i], weight="bold", path_effects=[Stroke(linewidth=2, foreground="white"),
                                                                      Normal()])


def snapshot_times(run: RunData) -> list[float]:
    """Start, while avoiding an obstacle, the formation, mid-change after the first event, end."""
    t = run.t
    end = float(t[-1])
    events = run.event_times
    first_end = events[0] if events else end
    near = np.asarray(run.avoiding("obstacle").any(axis=1), dtype=bool)
    avoiding = [float(t[j]) for j in range(len(t)) if t[j] < first_end and near[j]]
    phases = run.summary.phases
    reached = phases[0].reached_at if phases else None
    out = [0.0, avoiding[len(avoiding) // 2] if avoiding else first_end / 4,
           reached if reached is not None else first_end * 0.9]
    if events:
        out.append(events[0] + 0.3 * (phases[1].settling_time or 10.0))
    out.append(end)
    return sorted(out)      # in time order, whatever came first


def fig_snapshots(run: RunData, times: list[float] | None = None) -> Figure:
    """Fig. 4: snapshots of the mission."""
    times = snapshot_times(run) if times is None else times
    colors = robot_colors(run.n)
    b = data_bounds(run)
    fig, axes = new_figure(1, len(times), figsize=(3.2 * len(times), 3.6), squeeze=False)
    phases = run.summary.phases
    unreached = [k for k, ph in enumerate(phases) if ph.reached_at is None]
    for ax, tt in zip(axes[0], times, strict=True):
        j = int(np.clip(np.searchsorted(run.t, tt - 1e-9), 0, len(run.t) - 1))
        arena(ax, run, b)
        draw_robots(ax, run, j, colors)
        ax.set_title(f"t = {run.t[j]:.1f} s")
    note = ("" if not unreached else
            "; phase " + ", ".join(str(k) for k in unreached) + " never converged")
    fig.suptitle(f"{run.mission.name}: snapshots (grey rings: d/2 around the steered points{note})")
    return place(fig, left=0.75, bottom=0.6, top=0.72, wgap=0.75)


def fig_paths(run: RunData) -> Figure:
    """Fig. 5: paths; initial poses grey, final poses black."""
    colors = robot_colors(run.n)
    b = data_bounds(run)
    fig, ax = new_figure(figsize=(6.5, 6))
    arena(ax, run, b)
    r = max(run.model.body_radius, 0.01)
    title = f"{run.mission.name}: paths (grey: initial, black: final)"
    if run.n >= LARGE_TEAM:     # a sample of paths, evenly over the team; every start and end
        drawn = np.unique(np.linspace(0, run.n - 1, min(run.n, MAX_PATHS)).round().astype(int))
        way: Any = np.transpose(run.pose[:, drawn, :2], (1, 0, 2))
        paths = LineCollection(way, colors=[colors[i] for i in drawn], linewidths=0.6)
        paths.set_rasterized(True)
        ax.add_collection(paths)
        _discs(ax, run.pose[0, :, :2], r, facecolors="0.65", linewidths=0)
        _discs(ax, run.pose[-1, :, :2], r, facecolors="k", linewidths=0)
        if len(drawn) < run.n:
            title += f"; {len(drawn)} of {run.n} paths"
    else:
        for i in range(run.n):
            ax.plot(run.pose[:, i, 0], run.pose[:, i, 1], color=colors[i], lw=1.2, label=f"robot {i + 1}")
            ax.add_patch(CirclePatch(tuple(run.pose[0, i, :2]), r, color="0.65"))
            ax.add_patch(CirclePatch(tuple(run.pose[-1, i, :2]), r, color="k"))
    if run.n <= 12:
        ax.legend(fontsize=7, loc="best")
    ax.set_title(title)
    return place(fig, left=0.75)


def _events(ax: Axes, run: RunData, labels: bool = False) -> None:
    """Event times as dotted lines; with ``labels``, the event's kind written along the line."""
    for ph in run.summary.phases[1:]:
        ax.axvline(ph.start, color="0.4", ls=":", lw=1)
        if labels and ph.event:
            ax.annotate(ph.event, (ph.start, 1.0), xycoords=("data", "axes fraction"), rotation=90,
                        ha="right", va="top", fontsize=7, color="0.3", xytext=(-2, -2),
                        textcoords="offset points")


def _time_panels(fig: Figure, axes: Any, run: RunData, title: str, top: float = 0.5) -> Figure:
    """Event lines on every panel of a time plot (named on the top one) and a grid, then the
    title and layout (``top``: the margin above the panels, inches, for what is drawn there)."""
    for k, ax in enumerate(axes):
        _events(ax, run, labels=k == 0)
        ax.grid(alpha=0.3)
    fig.suptitle(title)
    return place(fig, left=0.85, top=top, hgap=0.2)


def _spread(ax: Axes, t: Any, values: Any, color: str = "k", low: bool = False) -> None:
    """A large team's values over time (T, n) as their spread: the 5–95 % band, the median and
    the largest (``low``: and the smallest) value at each time."""
    with np.errstate(all="ignore"):
        lo, med, hi = np.nanpercentile(values, [5, 50, 95], axis=1)
        top, bottom = np.nanmax(values, axis=1), np.nanmin(values, axis=1)
    n = values.shape[1]
    ax.fill_between(t, lo, hi, color=color, alpha=0.25, lw=0, label=f"5–95 % of the {n} robots")
    ax.plot(t, med, color=color, lw=1, label="median")
    ax.plot(t, top, color=color, lw=0.6, ls=":", label="largest" + (", smallest" if low else ""))
    if low:
        ax.plot(t, bottom, color=color, lw=0.6, ls=":")


def fig_formation_errors(run: RunData) -> Figure:
    """Fig. 6: norms of the rigid-formation error per robot, event times marked."""
    colors = robot_colors(run.n)
    fig, ax = new_figure(figsize=(7.5, 3.6))
    if run.n >= LARGE_TEAM:
        _spread(ax, run.t, run.formation_error)
    for i in range(run.n if run.n < LARGE_TEAM else 0):
        ax.plot(run.t, run.formation_error[:, i], color=colors[i], lw=1, label=f"robot {i + 1}")
    _events(ax, run, labels=True)
    ax.axhline(run.mission.metrics.tolerance, color="0.3", ls="--", lw=0.8, label="tolerance")
    ax.set_xlabel("t (s)")
    ax.set_ylabel(r"$\|\tilde{\sigma}_{f,i}\|$ (m)")
    ax.set_title("rigid formation task errors")
    ax.grid(alpha=0.3)
    if run.n <= 12 or run.n >= LARGE_TEAM:
        ax.legend(fontsize=7, ncol=2)
    return place(fig)


def fig_barycenter(run: RunData) -> Figure:
    """Fig. 7: barycenter, desired (dashed) and actual (solid)."""
    fig, ax = new_figure(figsize=(7.5, 3.6))
    actual = run.barycenter()
    for k, (name, c) in enumerate((("x", "tab:red"), ("y", "tab:green"))):
        ax.plot(run.t, actual[:, k], color=c, lw=1.3, label=rf"$\sigma_{{b,{name}}}$")
        ax.plot(run.t, run.barycenter_target[:, k], color=c, lw=1.3, ls="--",
                label=rf"$\sigma_{{b,d,{name}}}$")
    _events(ax, run, labels=True)
    ax.set_xlabel("t (s)")
    ax.set_ylabel("barycenter coordinate (m)")
    ax.set_title("barycenter task: desired (dashed) and actual (solid)")
    ax.grid(alpha=0.3)
    ax.legend(fontsize=8, ncol=2)
    return place(fig)


def _closest_pairs(p: Any) -> Any:
    """The smallest centre distance between two robots at each step of p (T, n, 2): over every
    pair for a small team, from a KD-tree for a large one (10 000 robots have 5·10⁷ pairs)."""
    n = p.shape[1]
    if n < LARGE_TEAM:
        i, j = np.triu_indices(n, 1)
        return np.min(np.linalg.norm(p[:, i] - p[:, j], axis=2), axis=1)
    from scipy.spatial import cKDTree

    nearest: Any = [cKDTree(step).query(step, k=2)[0] for step in p]     # (n, 2): itself, then the nearest
    return np.array([dist[:, 1].min() for dist in nearest])


def fig_distances(run: RunData) -> Figure:
    """Minimum robot–robot centre distance and minimum obstacle clearance over time."""
    fig, axes = new_figure(2, 1, figsize=(7.5, 5.2), sharex=True)
    p = run.pose[..., :2]
    r = run.model.body_radius
    if run.n > 1:
        axes[0].plot(run.t, _closest_pairs(p), color="k", lw=1)
    axes[0].axhline(2 * r, color="tab:red", lw=1, label="contact (2r)")
    if run.safety_distance is not None:
        axes[0].axhline(run.safety_distance, color="tab:blue", ls="--", lw=0.8, label="safety distance d")
    axes[0].set_ylabel("min robot–robot (m)")
    axes[0].legend(fontsize=7)
    if run.obstacles:
        flat = p.reshape(-1, 2)
        clear = np.min([ob.distance(flat).distance for ob in run.obstacles], axis=0).reshape(p.shape[:2]) - r
        axes[1].plot(run.t, clear.min(axis=1), color="k", lw=1)
    axes[1].axhline(0.0, color="tab:red", lw=1, label="contact")
    if run.safety_distance is not None:
        axes[1].axhline(run.safety_distance - r, color="tab:blue", ls="--", lw=0.8, label="safety band")
    axes[1].set_ylabel("min obstacle clearance (m)")
    axes[1].set_xlabel("t (s)")
    axes[1].legend(fontsize=7)
    return _time_panels(fig, axes, run, "safety: distances at the control rate")


def fig_activity(run: RunData) -> Figure:
    """When each robot's obstacle tasks were active: environment obstacles and other robots."""
    dt = float(run.t[1] - run.t[0]) if len(run.t) > 1 else 1.0
    sources = {s: run.avoiding(s) for s in ("obstacle", "robot")}
    if run.n >= LARGE_TEAM:     # how many robots avoid, not a row per robot
        fig, ax = new_figure(figsize=(7.5, 3.2))
        for source, color in (("obstacle", OBSTACLE_COLOR), ("robot", "tab:orange")):
            ax.step(run.t, sources[source].sum(axis=1), where="post", color=color, lw=1,
                    label=f"avoiding {'static obstacles' if source == 'obstacle' else 'other robots'}")
        ax.set_ylabel(f"robots (of {run.n})")
        ax.set_xlabel("t (s)")
        ax.set_xlim(run.t[0], run.t[-1] + dt)
        ax.set_ylim(bottom=0)
        ax.legend(fontsize=7)
        ax.set_title("robots whose obstacle tasks are active")
        _events(ax, run, labels=True)
        return place(fig, left=0.9)
    fig, ax = new_figure(figsize=(7.5, max(2.4, 0.6 + 0.3 * run.n)))
    for i in range(run.n):
        for source, color, off in (("obstacle", OBSTACLE_COLOR, 0.0), ("robot", "tab:orange", 0.4)):
            on = sources[source][:, i]
            starts = np.flatnonzero(np.diff(np.r_[0, on.astype(int)]) == 1)
            ends = np.flatnonzero(np.diff(np.r_[on.astype(int), 0]) == -1)
            ax.broken_barh([(run.t[a], (b - a + 1) * dt) for a, b in zip(starts, ends, strict=True)],
                           (i - 0.4 + off, 0.38), color=color)
    ax.set_yticks(range(run.n))
    ax.set_yticklabels([f"robot {i + 1}" for i in range(run.n)], fontsize=7)
    ax.set_xlabel("t (s)")
    ax.set_xlim(run.t[0], run.t[-1] + dt)
    ax.set_title("active obstacle tasks (blue: static obstacles, orange: other robots)")
    _events(ax, run, labels=True)
    return place(fig, left=0.7, right=0.3)


def fig_commands(run: RunData) -> Figure:
    """Commanded v and ω per robot with their saturation limits."""
    colors = robot_colors(run.n)
    fig, axes = new_figure(2, 1, figsize=(7.5, 5.2), sharex=True)
    if run.n >= LARGE_TEAM:
        _spread(axes[0], run.t, run.v, low=True)
        _spread(axes[1], run.t, np.rad2deg(run.omega), low=True)
        axes[0].legend(fontsize=7, ncol=3, loc="lower right", bbox_to_anchor=(1.0, 1.0), frameon=False)
    for i in range(run.n if run.n < LARGE_TEAM else 0):
        axes[0].plot(run.t, run.v[:, i], color=colors[i], lw=0.8, label=f"robot {i + 1}")
        axes[1].plot(run.t, np.rad2deg(run.omega[:, i]), color=colors[i], lw=0.8)
    if run.n <= 12:
        axes[0].legend(fontsize=7, ncol=min(run.n, 6), loc="lower right", bbox_to_anchor=(1.0, 1.0),
                       frameon=False)      # above the panel: the commands fill it
    vmax = getattr(run.model, "max_speed", None)
    wmax = getattr(run.model, "max_turn_rate", None)
    if vmax is not None and np.isfinite(vmax):
        for s in (-1, 1):
            axes[0].axhline(s * vmax, color="tab:red", ls="--", lw=0.8)
    if wmax is not None:
        for s in (-1, 1):
            axes[1].axhline(s * np.rad2deg(wmax), color="tab:red", ls="--", lw=0.8)
    axes[0].set_ylabel("v (m/s)")
    axes[1].set_ylabel("ω (deg/s)")
    axes[1].set_xlabel("t (s)")
    rows = 1 if run.n >= LARGE_TEAM else -(-run.n // 6) if run.n <= 12 else 0
    return _time_panels(fig, axes, run, "commands and their limits (red dashed)", top=0.5 + 0.2 * rows)


def fig_task_errors(run: RunData) -> Figure:
    """Every task's error norm ‖σ̃‖ over time, one panel per task, in priority order (any task,
    plug-ins included; a set-based task's error is its violation, zero while it is inactive); in
    a decentralized run a last panel shows each robot's observer error."""
    levels = list(run.log.levels.items())
    observer = run.log.estimate_error
    panels = max(1, len(levels) + (observer is not None))
    fig, axes = new_figure(panels, 1, figsize=(7.5, 1.2 + 1.5 * panels), sharex=True, squeeze=False)
    axes = axes[:, 0]
    for ax, (name, lv) in zip(axes, levels, strict=False):
        ax.plot(run.t, lv.error, color="k", lw=1, label="measured")
        if run.log.truth and np.isfinite(lv.true_error).any():
            ax.plot(run.t, lv.true_error, color="tab:blue", lw=0.8, ls="--", label="true")
        ax.set_ylabel(rf"$\|\tilde{{\sigma}}\|$ {name}", fontsize=8)
        ax.set_yscale("symlog", linthresh=1e-3)
        ax.set_ylim(bottom=0.0)         # a norm: no negative ticks
    if levels:
        axes[len(levels) - 1].legend(fontsize=7, loc="upper right")
    if observer is not None:      # a decentralized run: each robot's error in its estimate of the team
        ax = axes[-1]
        if run.n >= LARGE_TEAM:
            _spread(ax, run.t, observer)
        for i, color in enumerate(robot_colors(run.n) if run.n < LARGE_TEAM else []):
            ax.plot(run.t, observer[:, i], color=color, lw=0.8)
        ax.set_ylabel("observer error (m)", fontsize=8)
        ax.set_yscale("symlog", linthresh=1e-3)
        ax.set_ylim(bottom=0.0)
    axes[-1].set_xlabel("t (s)")
    return _time_panels(fig, axes, run, "task errors, highest priority first")


def caption(stem: str) -> str:
    """What a figure shows, for a person: its function's first docstring sentence."""
    doc = (FIGURES[stem].__doc__ or stem).strip().split("\n\n")[0]
    return " ".join(doc.split())


def verdict_color(ok: bool, stalls: int) -> str:
    """Green for a safe run that converged with no stall, amber when robots stalled on the way,
    red for a contact or a phase not reached."""
    return "#b3261e" if not ok else ("#9a6700" if stalls else "#1a7f37")


#: File stem → figure function, in report order.
FIGURES: dict[str, Callable[[RunData], Figure]] = {
    "fig4_snapshots": fig_snapshots,
    "fig5_paths": fig_paths,
    "fig6_formation_errors": fig_formation_errors,
    "fig7_barycenter": fig_barycenter,
    "distances": fig_distances,
    "obstacle_activity": fig_activity,
    "commands": fig_commands,
    "task_errors": fig_task_errors,
}


def figure_stem(name: str) -> str:
    """The :data:`FIGURES` stem a name stands for: the stem itself ("fig5_paths"), or one part of
    it that names no other figure ("fig5", "paths", "task_errors")."""
    if name in FIGURES:
        return name
    found = [stem for stem in FIGURES
             if isinstance(name, str) and name and (stem.startswith(name + "_") or stem.endswith("_" + name))]
    if len(found) != 1:
        raise ArgumentError("figure", f"one of {', '.join(FIGURES)} (or a part of one that names it "
                                      "alone, as 'fig5' or 'paths')", repr(name))
    return found[0]


def save_figure(fig: Figure, folder: Path, stem: str, formats: Sequence[str] = ("png", "svg")) -> list[Path]:
    """``stem.png`` (150 dpi) and ``stem.svg`` (``formats``: those of them) in ``folder``, each
    written atomically; no date in the metadata and fixed SVG ids, so the same figure gives the
    same bytes."""
    written = []
    for ext in formats:
        path = folder / f"{stem}.{ext}"
        tmp = path.with_name(f".{path.name}.tmp")
        try:
            with matplotlib.rc_context({"svg.hashsalt": "nsbcontrol"}):
                fig.savefig(tmp, dpi=DPI, format=ext,
                            metadata={"Date": None} if ext == "svg" else {"Software": None})
            tmp.replace(path)
        except BaseException:
            tmp.unlink(missing_ok=True)      # a full disk leaves no half figure behind
            raise
        written.append(path)
    return written


def write_figures(run: RunData, folder: Path | None = None, svg: bool = False,
                  helper: FigureHelper | None = None) -> list[Path]:
    """Every figure as PNG (150 dpi), and with ``svg`` as SVG too, into ``folder`` (default: the
    run folder); with a ``helper``, shared with its process."""
    out = Path(folder or run.folder)
    formats = FORMATS + (("svg",) if svg else ())

    def draw(stem: str) -> list[Path]:
        return save_figure(FIGURES[stem](run), out, stem, formats)

    stems = list(FIGURES)
    done = (helper.share(stems, draw, run.folder, out, formats) if helper is not None
            else {stem: draw(stem) for stem in stems})
    return [p for stem in stems for p in done[stem]]

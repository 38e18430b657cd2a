"""Analytic reference trajectories r(t) with their exact rates ṙ(t), for moving targets in mission files.

A task that tracks a moving target uses ``ṙ`` as the feed-forward ``sigma_d_dot`` of eq. (5), so
it follows the reference with zero steady-state error instead of lagging ``‖ṙ‖/Λ`` behind it.
Times are absolute mission time (s), positions m, angles in files ``*_deg`` (converted here).

* ``line``: ``r = start + velocity · max(t − t0, 0)``.
* ``circle``: ``r = c + R [cos φ, sin φ]``, ``φ = φ0 ± 2π (t − t0)/T`` (CCW unless ``clockwise``).
* ``lemniscate`` (of Gerono, a figure eight): ``r = c + a [sin φ, sin φ cos φ]``, ``φ = 2π (t − t0)/T``.
* ``waypoints``: piecewise linear through ``[t, x, y]`` rows, held outside their times.

Each also gives its *heading* ``φ(t) = atan2(ṙ_y, ṙ_x)`` (rad) and turn rate ``φ̇ = (ṙ × r̈)/‖ṙ‖²``
(rad/s) in closed form (:meth:`TrajectorySpec.heading`), which a formation that faces along its
path uses as its orientation and feed-forward. Where the reference stands still (before a line's
``t0``, a held waypoint) the heading is the one it last moved with (before any motion: the first).
"""

from __future__ import annotations

from collections.abc import Callable
from itertools import pairwise
from typing import Annotated

import numpy as np
from numpy.typing import NDArray
from pydantic import Field, model_validator

from .spec import XY, FieldIssue, Finite, NonNegative, Positive, Strict, exactly_one

FloatArray = NDArray[np.float64]
Reference = tuple[Callable[[float], FloatArray], Callable[[float], FloatArray]]
#: ``t ↦ (φ, φ̇)``: the direction a reference moves in (rad, CCW from x) and its turn rate (rad/s).
Heading = Callable[[float], tuple[float, float]]
Waypoints = list[tuple[float, float, float]]


class LinePath(Strict):
    start: XY = Field(description="Position at t0, m.")
    velocity: XY = Field(description="Constant velocity from t0 on, m/s.")
    t0: NonNegative = Field(0.0, description="Time the motion starts, s (held at start before).")


class CirclePath(Strict):
    center: XY = Field(description="Centre, m.")
    radius: Positive = Field(description="Radius, m.")
    period: Positive = Field(description="Time of one lap, s.")
    phase_deg: Finite = Field(0.0, description="Angle at t0 from the x axis, deg.")
    clockwise: bool = Field(False, description="Run clockwise (default: counter-clockwise).")
    t0: NonNegative = Field(0.0, description="Time of the phase angle, s.")


class LemniscatePath(Strict):
    center: XY = Field(description="Crossing point of the figure eight, m.")
    size: Positive = Field(description="Half width a (the eight spans 2a by a), m.")
    period: Positive = Field(description="Time of one figure eight, s.")
    t0: NonNegative = Field(0.0, description="Time it leaves the centre, s.")


class TrajectorySpec(Strict):
    """A moving reference: exactly one key."""

    line: LinePath | None = Field(None, description="A constant-velocity line.")
    circle: CirclePath | None = Field(None, description="A circle at constant speed.")
    lemniscate: LemniscatePath | None = Field(None, description="A figure eight (lemniscate of Gerono).")
    waypoints: Annotated[list[tuple[NonNegative, Finite, Finite]], Field(min_length=2)] | None = Field(
        None, description="[[t, x, y], …]: piecewise linear in absolute time (s, m).")

    @model_validator(mode="after")
    def _one(self) -> TrajectorySpec:
        exactly_one(self, ("line", "circle", "lemniscate", "waypoints"))
        if self.waypoints is not None:
            check_waypoints(self.waypoints, ("waypoints",))
        return self

    def reference(self) -> Reference:
        """``(r, ṙ)``: position (2,) and velocity (2,) as functions of time."""
        if self.line is not None:
            return line(self.line.start, self.line.velocity, self.line.t0)
        if self.circle is not None:
            c = self.circle
            return circle(c.center, c.radius, c.period, np.deg2rad(c.phase_deg), c.clockwise, c.t0)
        if self.lemniscate is not None:
            g = self.lemniscate
            return lemniscate(g.center, g.size, g.period, g.t0)
        if self.waypoints is None:     # the exactly-one rule guarantees a key
            raise FieldIssue((), "no trajectory given")
        return waypoints(self.waypoints)

    def heading(self) -> Heading:
        """``t ↦ (φ, φ̇)`` of this reference (module docstring), in closed form."""
        if self.line is not None:
            phi = float(np.arctan2(self.line.velocity[1], self.line.velocity[0]))
            return lambda t: (phi, 0.0)
        if self.circle is not None:
            c = self.circle
            w = (-1.0 if c.clockwise else 1.0) * 2.0 * np.pi / c.period
            side = np.copysign(np.pi / 2, w)           # the tangent leads the radius by ±90°
            phase = float(np.deg2rad(c.phase_deg))
            return lambda t: (phase + w * (t - c.t0) + side, w)
        if self.lemniscate is not None:
            return lemniscate_heading(self.lemniscate.period, self.lemniscate.t0)
        if self.waypoints is None:
            raise FieldIssue((), "no trajectory given")
        return waypoints_heading(self.waypoints)


def lemniscate_heading(period: float, t0: float = 0.0) -> Heading:
    """``ṙ ∝ [cos α, cos 2α]``, ``r̈ ∝ w [−sin α, −2 sin 2α]`` (α = w (t − t0)): ``φ̇ = w (sin α cos 2α −
    2 cos α sin 2α)/(cos² α + cos² 2α)``; the speed never vanishes (cos α = 0 gives cos 2α = −1)."""
    w = 2.0 * np.pi / period

    def heading(t: float) -> tuple[float, float]:
        a = w * (t - t0)
        c1, c2 = np.cos(a), np.cos(2.0 * a)
        rate = w * (np.sin(a) * c2 - 2.0 * c1 * np.sin(2.0 * a)) / (c1 * c1 + c2 * c2)
        return float(np.arctan2(c2, c1)), float(rate)

    return heading


def waypoints_heading(rows: Waypoints) -> Heading:
    """The direction of the segment the reference is on (turn rate 0: it turns at the corners);
    on a held segment or outside the times, the last segment it moved along (before: the first)."""
    w = np.asarray(rows, dtype=np.float64)
    step = np.diff(w[:, 1:], axis=0)
    moving = np.hypot(step[:, 0], step[:, 1]) > 0.0
    if not moving.any():
        return lambda t: (0.0, 0.0)
    angles = np.arctan2(step[:, 1], step[:, 0])
    first = int(np.argmax(moving))
    # the segment whose direction holds on each segment: itself if it moves, else the last one that did
    last = np.maximum.accumulate(np.where(moving, np.arange(len(moving)), -1))
    held = angles[np.where(last >= 0, last, first)]

    def heading(t: float) -> tuple[float, float]:
        k = int(np.clip(np.searchsorted(w[:, 0], t, side="right") - 1, 0, len(held) - 1))
        return float(held[k]), 0.0

    return heading


def check_waypoints(rows: Waypoints, loc: tuple[str, ...]) -> None:
    if any(b[0] <= a[0] for a, b in pairwise(rows)):
        raise FieldIssue(loc, "waypoint times must increase")


def line(start: XY, velocity: XY, t0: float = 0.0) -> Reference:
    s, vel = np.asarray(start, dtype=np.float64), np.asarray(velocity, dtype=np.float64)

    def r(t: float) -> FloatArray:
        return np.asarray(s + vel * max(t - t0, 0.0))

    def rate(t: float) -> FloatArray:
        return vel.copy() if t >= t0 else np.zeros(2)

    return r, rate


def circle(center: XY, radius: float, period: float, phase: float = 0.0, clockwise: bool = False,
           t0: float = 0.0) -> Reference:
    c = np.asarray(center, dtype=np.float64)
    w = (-1.0 if clockwise else 1.0) * 2.0 * np.pi / period

    def r(t: float) -> FloatArray:
        a = phase + w * (t - t0)
        return np.asarray(c + radius * np.array([np.cos(a), np.sin(a)]))

    def rate(t: float) -> FloatArray:
        a = phase + w * (t - t0)
        return np.asarray(radius * w * np.array([-np.sin(a), np.cos(a)]))

    return r, rate


def lemniscate(center: XY, size: float, period: float, t0: float = 0.0) -> Reference:
    c = np.asarray(center, dtype=np.float64)
    w = 2.0 * np.pi / period

    def r(t: float) -> FloatArray:
        a = w * (t - t0)
        return np.asarray(c + size * np.array([np.sin(a), np.sin(a) * np.cos(a)]))

    def rate(t: float) -> FloatArray:
        a = w * (t - t0)
        return np.asarray(size * w * np.array([np.cos(a), np.cos(2.0 * a)]))

    return r, rate


def waypoints(rows: Waypoints) -> Reference:
    """Piecewise linear through [t, x, y] rows, its rate the segment's slope; held outside them."""
    w = np.asarray(rows, dtype=np.float64)
    ts = w[:, 0]

    def r(t: float) -> FloatArray:
        return np.array([np.interp(t, ts, w[:, 1]), np.interp(t, ts, w[:, 2])])

    def rate(t: float) -> FloatArray:
        if t < ts[0] or t >= ts[-1]:
            return np.zeros(2)
        k = int(np.searchsorted(ts, t, side="right")) - 1
        slope: FloatArray = (w[k + 1, 1:] - w[k, 1:]) / (ts[k + 1] - ts[k])
        return slope

    return r, rate

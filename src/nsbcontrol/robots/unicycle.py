"""Differential-drive unicycles: heading controllers from NSB point velocities to (v, ω), saturation,
wheel speeds and exact integration of constant (v, ω)."""

from __future__ import annotations

from dataclasses import dataclass
from typing import Annotated, Any, Literal

import numpy as np
from pydantic import Field

from .. import _validate as val
from ..errors import ArgumentError
from ..registry import register_robot
from ..spec import NonNegative, Positive, Strict
from .base import (
    HEADING,
    POINT_AHEAD,
    ROBOTARIUM,
    UNICYCLE,
    BoolArray,
    Command,
    FloatArray,
    KernelModel,
    RobotModel,
    wrap_angle,
)

_CONTROLLER_CODES = {"heading": HEADING, "point_ahead": POINT_AHEAD, "robotarium": ROBOTARIUM}

HEADING_CONTROLLERS = ("heading", "point_ahead", "robotarium")
SATURATIONS = ("scale", "clip")


class UnicycleOverrides(Strict):
    """Overrides of a differential-drive model's parameters (unset: the preset's value)."""

    body_radius: NonNegative | None = Field(None, description="Body radius, m.")
    wheel_base: Positive | None = Field(None, description="Distance between the wheels, m.")
    max_speed: Positive | None = Field(None, description="Linear speed limit, m/s.")
    max_turn_rate_deg: Positive | None = Field(None, description="Turn-rate limit, deg/s.")
    heading_controller: Literal["heading", "point_ahead", "robotarium"] | None = Field(
        None, description="From NSB velocity to (v, ω).")
    heading_gain: Positive | None = Field(None, description="k_θ of the heading controller, 1/s.")
    look_ahead: Positive | None = Field(None, description="ℓ of the point_ahead controller, m.")
    saturation: Literal["scale", "clip"] | None = Field(None, description="How v and ω are limited.")
    speed_unit: Positive | None = Field(None, description="Wheel speed of one integer command unit, m/s.")
    max_units: Annotated[int, Field(strict=True, ge=1)] | None = Field(
        None, description="Largest wheel command, units.")
    wheel_lag: Positive | None = Field(None, description="Time constant of the wheel-speed loop, s.")

    def parameters(self) -> dict[str, Any]:
        """The overrides set, as model arguments in SI (degrees converted here, once)."""
        o = self.model_dump(exclude_none=True)
        if "max_turn_rate_deg" in o:
            o["max_turn_rate"] = float(np.deg2rad(o.pop("max_turn_rate_deg")))
        return o


@register_robot
@dataclass(frozen=True)
class Unicycle(RobotModel):
    """A differential-drive robot: ``ẋ = v cos θ, ẏ = v sin θ, θ̇ = ω``; wheels ``v_R,L = v ± ω L/2``.

    Heading controllers (``u`` is the NSB velocity of the robot, m/s):

    * ``heading``: ``e = wrap(atan2(u_y, u_x) − θ)``, ``v = ‖u‖ max(cos e, 0)``, ``ω = k_θ e``
      (turn on the spot when the robot faces away from ``u``).
    * ``point_ahead``: the NSB steers the point ``ℓ`` ahead of the axle centre; the near-identity
      diffeomorphism inverts exactly: ``v = u·(cos θ, sin θ)``, ``ω = u·(−sin θ, cos θ)/ℓ``.
    * ``robotarium``: Robotarium's single-integrator-to-unicycle map,
      ``v = u·(cos θ, sin θ)``, ``ω = ω_max atan2(u·(−sin θ, cos θ), v)/(π/2)``, ω clipped to ±ω_max.

    Saturation of ``|v| ≤ max_speed`` and ``|ω| ≤ max_turn_rate``: ``"scale"`` divides both by the
    same factor (keeps the curvature), ``"clip"`` clips each. With ``speed_unit`` set, wheel speeds
    are sent as integers ``round(v_wheel / speed_unit)`` within ±``max_units`` and the robot moves
    with the quantized speeds. ``wheel_lag`` (s) adds a first-order lag of the wheel-speed loop.

    Poses integrate exactly for piecewise-constant (v, ω):
    ``Δx = v dt sinc(ω dt/2) cos(θ + ω dt/2)``, ``Δy = v dt sinc(ω dt/2) sin(θ + ω dt/2)``.
    """

    body_radius: float = 0.04
    wheel_base: float = 0.053
    max_speed: float = 0.20
    max_turn_rate: float = np.pi
    heading_controller: Literal["heading", "point_ahead", "robotarium"] = "heading"
    heading_gain: float = 4.0
    look_ahead: float = 0.02
    saturation: Literal["scale", "clip"] = "scale"
    speed_unit: float | None = None
    max_units: int = 127
    wheel_lag: float | None = None
    kind = "unicycle"
    Spec = UnicycleOverrides

    @classmethod
    def from_spec(cls, spec: UnicycleOverrides) -> Unicycle:
        return cls(**spec.parameters())

    def __post_init__(self) -> None:
        name = self.kind
        for field in ("wheel_base", "max_speed", "max_turn_rate", "heading_gain", "look_ahead"):
            val.positive_scalar(getattr(self, field), f"{name}.{field}")
        val.positive_scalar(self.body_radius, f"{name}.body_radius", allow_zero=True)
        if self.heading_controller not in HEADING_CONTROLLERS:
            raise ArgumentError(f"{name}.heading_controller", f"one of {HEADING_CONTROLLERS}",
                                repr(self.heading_controller))
        if self.saturation not in SATURATIONS:
            raise ArgumentError(f"{name}.saturation", f"one of {SATURATIONS}", repr(self.saturation))
        if self.speed_unit is not None:
            val.positive_scalar(self.speed_unit, f"{name}.speed_unit")
            if not isinstance(self.max_units, int) or self.max_units < 1:
                raise ArgumentError(f"{name}.max_units", "an integer >= 1", repr(self.max_units))
        if self.wheel_lag is not None:
            val.positive_scalar(self.wheel_lag, f"{name}.wheel_lag")

    def kernel_model(self) -> KernelModel | None:
        if self.wheel_lag is not None:      # the compiled arcs have no wheel lag
            return None
        return KernelModel(_CONTROLLER_CODES[self.heading_controller], self.heading_gain, self.look_ahead,
                           self.max_speed, self.max_turn_rate, float(self.saturation == "clip"),
                           self.wheel_base, self.speed_unit or 0.0, float(self.max_units), UNICYCLE)

    @property
    def has_units(self) -> bool:  # type: ignore[override]
        return self.speed_unit is not None

    def control_points(self, poses: FloatArray) -> FloatArray:
        if self.heading_controller != "point_ahead":
            return poses[:, :2]
        th = poses[:, 2]
        return np.asarray(poses[:, :2] + self.look_ahead * np.stack([np.cos(th), np.sin(th)], axis=1))

    def body_velocity(self, poses: FloatArray, u: FloatArray) -> tuple[FloatArray, FloatArray]:
        """The heading controller: (v, ω) before saturation."""
        th = poses[:, 2]
        c, s = np.cos(th), np.sin(th)
        along = c * u[:, 0] + s * u[:, 1]
        across = -s * u[:, 0] + c * u[:, 1]
        if self.heading_controller == "heading":
            speed = np.hypot(u[:, 0], u[:, 1])
            e = np.where(speed > 1e-12, np.arctan2(across, along), 0.0)
            return speed * np.maximum(np.cos(e), 0.0), self.heading_gain * e
        if self.heading_controller == "point_ahead":
            return along, across / self.look_ahead
        omega = self.max_turn_rate * np.arctan2(across, along) / (np.pi / 2)
        return along, np.clip(omega, -self.max_turn_rate, self.max_turn_rate)

    def saturate(self, v: FloatArray, omega: FloatArray) -> tuple[FloatArray, FloatArray,
                                                                  BoolArray, BoolArray]:
        """Apply the speed limits; returns (v, ω, v was limited, ω was limited)."""
        rv = np.abs(v) / self.max_speed
        rw = np.abs(omega) / self.max_turn_rate
        sat_v, sat_w = rv > 1.0, rw > 1.0
        if self.saturation == "scale":
            k = np.maximum(1.0, np.maximum(rv, rw))
            return v / k, omega / k, sat_v, sat_w
        return (np.clip(v, -self.max_speed, self.max_speed),
                np.clip(omega, -self.max_turn_rate, self.max_turn_rate), sat_v, sat_w)

    def wheels(self, v: FloatArray, omega: FloatArray) -> FloatArray:
        """Wheel speeds [left, right] (n, 2), m/s."""
        half = 0.5 * self.wheel_base * omega
        return np.stack([v - half, v + half], axis=1)

    def body_from_wheels(self, wheels: FloatArray) -> tuple[FloatArray, FloatArray]:
        """(v, ω) of wheel speeds (..., 2) [left, right]."""
        return (0.5 * (wheels[..., 0] + wheels[..., 1]),
                (wheels[..., 1] - wheels[..., 0]) / self.wheel_base)

    def command(self, poses: FloatArray, u: FloatArray) -> Command:
        v, omega = self.body_velocity(poses, u)
        v, omega, sat_v, sat_w = self.saturate(v, omega)
        return self._wheel_command(v, omega, sat_v, sat_w)

    def take(self, commands: FloatArray) -> Command:
        """[v, ω] (n, 2), m/s and rad/s, as the robots take them: within the speed limits, then as
        wheel speeds (quantized to the robot's units, clipped to its largest, where it takes them;
        a command this model made comes back the same, unit for unit)."""
        v, omega = commands[:, 0], commands[:, 1]
        sat_v, sat_w = np.zeros(len(v), dtype=bool), np.zeros(len(v), dtype=bool)
        if self.speed_unit is None:     # a quantized command may lie above the limit by half a unit
            v, omega, sat_v, sat_w = self.saturate(v, omega)
        return self._wheel_command(v, omega, sat_v, sat_w)

    def _wheel_command(self, v: FloatArray, omega: FloatArray, sat_v: BoolArray, sat_w: BoolArray) -> Command:
        """(v, ω) as wheel speeds, quantized to the robot's units where it takes them."""
        wheel = self.wheels(v, omega)
        units = None
        if self.speed_unit is not None:
            units = np.clip(np.rint(wheel / self.speed_unit), -self.max_units,
                            self.max_units).astype(np.int64)
            wheel = np.asarray(units * self.speed_unit, dtype=np.float64)
            v, omega = self.body_from_wheels(wheel)
        return Command(wheel, v, omega, units, sat_v, sat_w)

    def slowed(self, cmd: Command, factor: FloatArray) -> Command:
        """v scaled by ``factor``, ω kept, re-quantized (rounding is symmetric, so factor 0 turns in
        place exactly)."""
        return self._wheel_command(cmd.v * factor, cmd.omega, cmd.saturated_v, cmd.saturated_omega)

    def integrate(self, poses: FloatArray, actuators: FloatArray, state: FloatArray,
                  dt: float) -> tuple[FloatArray, FloatArray, FloatArray, FloatArray]:
        if self.wheel_lag is None:
            wheel = actuators
            end_state = actuators[-1].copy()
        else:
            # first-order lag toward each step's command; the mean over the step is exact
            a = np.exp(-dt / self.wheel_lag)
            mean_gain = self.wheel_lag / dt * (1.0 - a)
            wheel = np.empty_like(actuators)
            w = state.copy()
            for k in range(actuators.shape[0]):
                target = actuators[k]
                wheel[k] = target + (w - target) * mean_gain
                w = target + (w - target) * a
            end_state = w
        v, omega = self.body_from_wheels(wheel)
        dth = omega * dt
        theta_end = poses[None, :, 2] + np.cumsum(dth, axis=0)
        mid = theta_end - 0.5 * dth
        step = v * dt * np.sinc(dth / (2.0 * np.pi))        # np.sinc(x) = sin(πx)/(πx)
        out = np.empty(actuators.shape[:2] + (3,))
        out[..., 0] = poses[None, :, 0] + np.cumsum(step * np.cos(mid), axis=0)
        out[..., 1] = poses[None, :, 1] + np.cumsum(step * np.sin(mid), axis=0)
        out[..., 2] = wrap_angle(theta_end)
        return out, v, omega, end_state

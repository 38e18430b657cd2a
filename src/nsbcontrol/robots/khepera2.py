"""The Khepera II preset (K-Team): the paper's robot, with SerCom wheel-speed units."""

from __future__ import annotations

import numpy as np

from ..registry import ROBOTS
from .unicycle import Unicycle, UnicycleOverrides

#: Body diameter with the Bluetooth turret, m (the paper: "approximative dimension of 8 cm").
BODY_DIAMETER = 0.08
#: Distance between the wheels, m (K-Team Khepera II manual).
WHEEL_BASE = 0.053
#: One SerCom speed unit: 8 mm/s of wheel speed (the ``D,l,r`` command).
SPEED_UNIT = 0.008
#: Largest SerCom speed command.
MAX_UNITS = 127
#: The paper's saturations: 20 cm/s and 180°/s.
MAX_SPEED = 0.20
MAX_TURN_RATE = np.deg2rad(180.0)


def khepera2(**overrides: object) -> Unicycle:
    """A Khepera II: a differential drive of wheel base 0.053 m, 0.08 m across, whose wheel speeds
    are integers of 8 mm/s. One unit on both wheels is the paper's ≈0.8 cm/s quantum of v; one unit
    between them is 0.008/0.053 rad/s ≈ 8.6°/s, the paper's ≈9°/s quantum of ω."""
    params: dict[str, object] = dict(body_radius=BODY_DIAMETER / 2, wheel_base=WHEEL_BASE,
                                     max_speed=MAX_SPEED, max_turn_rate=MAX_TURN_RATE,
                                     speed_unit=SPEED_UNIT, max_units=MAX_UNITS)
    params.update(overrides)
    return Unicycle(**params)  # type: ignore[arg-type]


def _from_spec(spec: UnicycleOverrides) -> Unicycle:
    return khepera2(**spec.parameters())


ROBOTS.add("khepera2", UnicycleOverrides, _from_spec, khepera2,
           "The Khepera II (K-Team), the paper's robot: a unicycle with SerCom wheel-speed units.")

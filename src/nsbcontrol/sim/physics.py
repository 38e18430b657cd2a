"""The team in MuJoCo: rigid bodies on two motor-driven wheels, friction and contacts nobody here wrote.

``world: mujoco`` in a mission (or ``--set world=mujoco``) simulates it on MuJoCo (the ``mujoco``
extra) instead of the kinematic world. Each robot is a cylinder of the model's body radius on two
wheels with hinge joints, held level by two frictionless casters; a velocity servo drives each
wheel towards the commanded wheel speed (already quantized to the firmware's units by the model)
with a torque limit, and the wheels roll on the floor with friction, so a robot accelerates and
turns as its motors and the floor let it, slips when they do not, and stops against what it hits.
A point robot is a holonomic base of the same body, driven in x and y as strongly as those two
motors drive it forward.
Obstacles are static geoms of the same outlines: a segment or a polyline's edges as thin walls, a
disc as a cylinder, a convex polygon as a prism, another polygon as walls along its edges.

Measurements, their noise, the control period and the command latency are those of the kinematic
world (:class:`~nsbcontrol.sim.kinematic.SimulatedRobots`, which this world extends): only the
integration of a control period differs. A contact is MuJoCo's: a robot's geom touching an
obstacle's or another robot's, found by MuJoCo's collision detection at every substep, with its
depth; the safety monitor counts those, not a distance test. Same mission and seed, same run (MuJoCo
steps deterministically on one thread).

The Khepera II's values where its manual gives them (:data:`KHEPERA2`): mass, wheel base, body
size; the others are this module's, documented in ``docs/howto/mujoco.md``.
"""

from __future__ import annotations

import itertools
from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

from ..errors import NSBError
from ..mission.schema import Mission
from ..obstacles import Circle, Obstacle, Point, Polygon, Polyline, Segment
from ..robots import RobotModel, drive, wrap_angle
from .kinematic import SimulatedRobots

FloatArray = NDArray[np.float64]


@dataclass(frozen=True)
class Body:
    """The physical robot (SI units). ``substeps``: MuJoCo steps per physics step of the mission."""

    mass: float = 0.080             #: kg, the Khepera II manual ("about 80 g")
    height: float = 0.030           #: m, the body's height (the manual: 30 mm)
    wheel_radius: float = 0.008     #: m: 600 encoder pulses a wheel turn at 12 pulses a mm
    wheel_mass: float = 0.004       #: kg each (part of ``mass``)
    wheel_torque: float = 1.5e-3    #: N·m, the most each motor gives at its wheel (assumed)
    wheel_gain: float = 1e-3        #: N·m·s/rad, the velocity servo's gain (assumed)
    friction: float = 0.9           #: wheel–floor sliding friction (rubber on a table, assumed)
    wall_height: float = 0.05       #: m
    wall_thickness: float = 0.002   #: m, a segment's wall (its outline has none)
    substeps: int = 2


KHEPERA2 = Body()
#: A physics step's touching geoms: the step, MuJoCo's geom1 and geom2 of each contact, its dist.
_Touching = tuple[int, NDArray[np.intp], NDArray[np.intp], NDArray[np.float64]]
#: A contact lasts until its bodies have been apart this long, s: a body pushed against another
#: chatters in and out of touch, one contact, not hundreds.
APART = 0.1
# Who collides with whom (MuJoCo's contype/conaffinity bits): the floor with the wheels and the
# casters, the robots' bodies with each other and with the obstacles; nothing else is checked.
_ON_FLOOR = 'contype="1" conaffinity="0"'
_BODIES = 'contype="2" conaffinity="2"'
_WALLS = 'contype="0" conaffinity="2"'


def _box(name: str, a: FloatArray, b: FloatArray, body: Body) -> str:
    mid, d = 0.5 * (a + b), b - a
    half = 0.5 * float(np.hypot(d[0], d[1]))
    yaw = float(np.degrees(np.arctan2(d[1], d[0])))
    return (f'<geom name="{name}" type="box" size="{max(half, body.wall_thickness)} {body.wall_thickness} '
            f'{body.wall_height / 2}" pos="{mid[0]} {mid[1]} {body.wall_height / 2}" euler="0 0 {yaw}" '
            f'{_WALLS} rgba="0.12 0.47 0.71 1"/>')


def _convex(v: FloatArray) -> bool:
    d = np.roll(v, -1, axis=0) - v
    cross = d[:, 0] * np.roll(d, -1, axis=0)[:, 1] - d[:, 1] * np.roll(d, -1, axis=0)[:, 0]
    return bool((cross >= -1e-12).all() or (cross <= 1e-12).all())


def obstacle_geoms(k: int, ob: Obstacle, body: Body) -> tuple[list[str], list[str]]:
    """The MJCF geoms (and meshes) of obstacle ``k``, named ``obstacle<k>_…``."""
    h = body.wall_height
    if isinstance(ob, (Circle, Point)):
        r = max(ob.radius if isinstance(ob, Circle) else 0.0, body.wall_thickness)
        c = np.asarray(ob.vertices, dtype=np.float64).reshape(-1, 2)[0]
        return [f'<geom name="obstacle{k}_0" type="cylinder" size="{r} {h / 2}" pos="{c[0]} {c[1]} {h / 2}" '
                f'{_WALLS} rgba="0.12 0.47 0.71 1"/>'], []
    v = np.asarray(ob.vertices, dtype=np.float64).reshape(-1, 2)
    if isinstance(ob, Polygon) and _convex(v):
        verts = " ".join(f"{x} {y} {z}" for x, y in v for z in (0.0, h))
        return ([f'<geom name="obstacle{k}_0" type="mesh" mesh="obstacle{k}" {_WALLS} '
                 'rgba="0.12 0.47 0.71 1"/>'],
                [f'<mesh name="obstacle{k}" vertex="{verts}"/>'])
    if isinstance(ob, (Segment, Polyline, Polygon)):
        edges = list(itertools.pairwise(v))
        if isinstance(ob, Polygon):
            edges.append((v[-1], v[0]))
        return [_box(f"obstacle{k}_{e}", a, b, body) for e, (a, b) in enumerate(edges)], []
    raise NSBError(f"world: mujoco: obstacle {k + 1} ({type(ob).__name__}) has no MuJoCo form "
                   "(segments, polylines, polygons, discs and points have)")


def robot_body(i: int, pose: FloatArray, radius: float, wheel_base: float | None,
               body: Body) -> tuple[str, str]:
    """Robot ``i``'s MJCF body at ``pose`` [x, y, θ], of the model's ``radius`` and ``wheel_base``
    (m), and its two wheel motors; with no wheel base, a holonomic base (:func:`holonomic_body`)."""
    if wheel_base is None:
        return holonomic_body(i, pose, radius, body)
    r, wb = body.wheel_radius, wheel_base
    chassis = body.mass - 2 * body.wheel_mass
    z0 = 0.002 + body.height / 2                      # the chassis clears the floor by 2 mm
    caster = 0.002 + 0.5 * (r - 0.002)
    x, y, th = (float(c) for c in pose)
    wheels = "".join(
        f'<body name="wheel{i}_{side}" pos="0 {sign * wb / 2} {r - z0}">'
        f'<joint name="wheel{i}_{side}" type="hinge" axis="0 1 0"/>'
        f'<geom name="wheel{i}_{side}" type="sphere" size="{r}" '
        f'mass="{body.wheel_mass}" friction="{body.friction} 0.001 0.0001" condim="3" priority="1" '
        f'{_ON_FLOOR} rgba="0.1 0.1 0.1 1"/></body>'
        for side, sign in (("left", 1), ("right", -1)))
    casters = "".join(
        f'<geom name="caster{i}_{k}" type="sphere" size="{caster}" pos="{sx * 0.6 * radius} 0 {caster - z0}" '
        f'mass="0.001" friction="0 0 0" condim="1" priority="1" {_ON_FLOOR} rgba="0.5 0.5 0.5 1"/>'
        for k, sx in enumerate((1.0, -1.0)))
    xml = (f'<body name="robot{i}" pos="{x} {y} {z0}" euler="0 0 {np.degrees(th)}">'
           f'<freejoint name="robot{i}"/>'
           f'<geom name="robot{i}" type="cylinder" size="{radius} {body.height / 2}" mass="{chassis}" '
           f'{_BODIES} rgba="0.85 0.33 0.1 1"/>{casters}{wheels}</body>')
    motors = "".join(
        f'<velocity name="motor{i}_{side}" joint="wheel{i}_{side}" kv="{body.wheel_gain}" '
        f'forcelimited="true" forcerange="{-body.wheel_torque} {body.wheel_torque}"/>'
        for side in ("left", "right"))
    return xml, motors


def holonomic_body(i: int, pose: FloatArray, radius: float, body: Body) -> tuple[str, str]:
    """Robot ``i`` as a holonomic base (the point model): a cylinder of the body's mass sliding in
    x and y at a fixed heading, each axis driven by a velocity servo as strong as the differential
    drive's two motors together (gain 2·k/r², force 2·τ/r: the same top acceleration and the same
    stiffness at the floor); the floor carries it without friction (the drive is its only force)."""
    x, y, th = (float(c) for c in pose)
    z0 = 0.002 + body.height / 2
    c, s = np.cos(th), np.sin(th)
    # a joint's axis is in its body's frame, turned by θ: these are the world's x and y
    xml = (f'<body name="robot{i}" pos="{x} {y} {z0}" euler="0 0 {np.degrees(th)}">'
           f'<joint name="robot{i}_x" type="slide" axis="{c} {-s} 0"/>'
           f'<joint name="robot{i}_y" type="slide" axis="{s} {c} 0"/>'
           f'<geom name="robot{i}" type="cylinder" size="{radius} {body.height / 2}" mass="{body.mass}" '
           f'{_BODIES} rgba="0.85 0.33 0.1 1"/></body>')
    gain, force = 2 * body.wheel_gain / body.wheel_radius ** 2, 2 * body.wheel_torque / body.wheel_radius
    motors = "".join(
        f'<velocity name="motor{i}_{axis}" joint="robot{i}_{axis}" kv="{gain}" '
        f'forcelimited="true" forcerange="{-force} {force}"/>'
        for axis in ("x", "y"))
    return xml, motors


def scene_xml(obstacles: list[Obstacle], poses: FloatArray, radius: float, wheel_base: float | None,
              timestep: float, body: Body) -> str:
    """The MJCF of a team at ``poses`` (n, 3) among ``obstacles``."""
    geoms, meshes = [], []
    for k, ob in enumerate(obstacles):
        g, m = obstacle_geoms(k, ob, body)
        geoms += g
        meshes += m
    robots = [robot_body(i, p, radius, wheel_base, body) for i, p in enumerate(poses)]
    return (f'<mujoco model="nsbcontrol"><option timestep="{timestep}" integrator="implicitfast"/>'
            f'<asset>{"".join(meshes)}</asset>'
            '<worldbody><geom name="floor" type="plane" size="0 0 0.05" friction="1 0.005 0.0001" '
            'contype="1" conaffinity="1"/>'
            f'{"".join(geoms)}{"".join(b for b, _ in robots)}</worldbody>'
            f'<actuator>{"".join(m for _, m in robots)}</actuator></mujoco>')


def _poses(xpos: FloatArray, xquat: FloatArray) -> FloatArray:
    """Poses [x, y, θ] (S, n, 3) of bodies at ``xpos`` (S, n, 3) turned by ``xquat`` (S, n, 4),
    MuJoCo's [w, x, y, z]: the heading is the yaw of the body's x axis."""
    w, x, y, z = np.moveaxis(xquat, -1, 0)
    out = np.empty(xpos.shape[:2] + (3,))
    out[..., :2] = xpos[..., :2]
    out[..., 2] = wrap_angle(np.arctan2(2.0 * (w * z + x * y), 1.0 - 2.0 * (y * y + z * z)))
    return out


def require(mission: Mission) -> None:
    """NSBError now, before anything is compiled or started, when ``mission`` runs in MuJoCo and
    MuJoCo is not installed (a mission file naming it stays readable without it: its runs are)."""
    import importlib.util

    if mission.world == "mujoco" and importlib.util.find_spec("mujoco") is None:
        raise NSBError(_MISSING)


_MISSING = "world: mujoco needs MuJoCo: pip install 'nsbcontrol[mujoco]' (or pick world: kinematic)"


class MujocoRobots(SimulatedRobots):
    """The simulated world of :class:`~nsbcontrol.sim.kinematic.SimulatedRobots` with each control
    period integrated by MuJoCo, and its contacts kept for the safety monitor (:meth:`contacts`)."""

    def __init__(self, mission: Mission, model: RobotModel, poses: FloatArray, noise_rng: np.random.Generator,
                 obstacles: list[Obstacle], body: Body = KHEPERA2) -> None:
        try:
            import mujoco
        except ImportError:
            raise NSBError(_MISSING) from None
        wheel_base = drive(model)
        super().__init__(mission, model, poses, noise_rng)
        self._mj = mujoco
        self.body = body
        self.n_obstacles = len(obstacles)
        #: What each actuator value is multiplied by for MuJoCo's control: a wheel speed (m/s) by
        #: 1/r for its wheel's rad/s; a holonomic base's velocity (m/s) is the servo's own.
        self._ctrl_scale = 1.0 / body.wheel_radius if wheel_base is not None else 1.0
        xml = scene_xml(obstacles, poses, float(model.body_radius), wheel_base,
                        self.dt / body.substeps, body)
        try:
            self.mjm = mujoco.MjModel.from_xml_string(xml)
        except ValueError as exc:       # a degenerate outline (a polygon of no area, …)
            raise NSBError(f"world: mujoco: MuJoCo cannot build the scene ({exc}); check the obstacles' "
                           "outlines, or pick world: kinematic") from None
        self.mjd = mujoco.MjData(self.mjm)
        mujoco.mj_forward(self.mjm, self.mjd)
        geom = mujoco.mjtObj.mjOBJ_GEOM
        names = [mujoco.mj_id2name(self.mjm, geom, g) or "" for g in range(self.mjm.ngeom)]
        #: Each geom's robot (−1: none) and obstacle (−1: none).
        self.geom_robot = np.full(self.mjm.ngeom, -1, dtype=np.intp)
        self.geom_obstacle = np.full(self.mjm.ngeom, -1, dtype=np.intp)
        for g, name in enumerate(names):
            if name.startswith("obstacle"):
                self.geom_obstacle[g] = int(name[len("obstacle"):].split("_")[0])
            else:
                root = int(self.mjm.body_rootid[self.mjm.geom_bodyid[g]])
                broot = mujoco.mj_id2name(self.mjm, mujoco.mjtObj.mjOBJ_BODY, root) or ""
                if broot.startswith("robot"):
                    self.geom_robot[g] = int(broot[len("robot"):])
        self.geom_floor = np.array([name == "floor" for name in names])
        self._chassis = np.array([mujoco.mj_name2id(self.mjm, mujoco.mjtObj.mjOBJ_BODY, f"robot{i}")
                                  for i in range(self.n)], dtype=np.intp)
        self._blocks: list[tuple[float, FloatArray, FloatArray]] = []
        self._held_pairs = np.full((self.n, self.n), -1, dtype=np.intp)
        self._held_walls = np.full((self.n, self.n_obstacles), -1, dtype=np.intp)

    def _integrate(self, block: FloatArray) -> FloatArray:
        """The true poses (S, n, 3) at the end of each physics step of ``block`` (S, n, 2), the
        wheel speeds commanded at each (m/s); the contacts of each kept for :meth:`contacts`."""
        S, n, m = block.shape[0], self.n, self.n_obstacles
        scale, sub = self._ctrl_scale, self.body.substeps
        mjd, step = self.mjd, self._mj.mj_step
        floor = self.geom_floor
        xpos, xquat = np.empty((S, n, 3)), np.empty((S, n, 4))
        chassis = self._chassis
        # the touching geoms of each step, kept raw: what they mean is worked out for the block
        # at once (a robot pushed against a wall touches it at every step of a long stretch)
        seen: list[_Touching] = []
        for s in range(S):
            mjd.ctrl[:] = (block[s] * scale).reshape(-1)     # per robot [left, right] rad/s or [vx, vy] m/s
            step(self.mjm, mjd, sub)
            xpos[s], xquat[s] = mjd.xpos[chassis], mjd.xquat[chassis]
            con = mjd.contact
            g1, g2 = con.geom1, con.geom2
            if len(g1) and not (floor[g1] | floor[g2]).all():
                seen.append((s, g1.copy(), g2.copy(), con.dist.copy()))
        pairs, walls = self._held(S, n, m, seen)
        self._blocks.append((self.tick * self.dt, pairs, walls))
        return _poses(xpos, xquat)

    def _held(self, S: int, n: int, m: int, seen: list[_Touching]) -> tuple[FloatArray, FloatArray]:
        """Each step's contact depth of each robot pair (S, n, n) and robot–obstacle pair (S, n, m)
        from the touching geoms ``seen`` at some of the block's S steps: the depth while they
        touch, 0 while they have been apart for at most :data:`APART` since (and from the blocks
        before: :attr:`_held_pairs`, :attr:`_held_walls`, the steps since they last touched, −1
        when not held), NaN otherwise."""
        pairs, walls = np.full((S, n, n), np.nan), np.full((S, n, m), np.nan)
        held_p, held_w = self._held_pairs, self._held_walls
        if not seen and (held_p < 0).all() and (held_w < 0).all():
            return pairs, walls
        # how near each pair is at each step, the deepest of its contacts (negative: touching; inf: apart)
        deep_p, deep_w = np.full((S, n, n), np.inf), np.full((S, n, max(m, 1)), np.inf)
        if seen:
            at = np.concatenate([np.full(len(g1), s, dtype=np.intp) for s, g1, _, _ in seen])
            g1 = np.concatenate([g for _, g, _, _ in seen])
            g2 = np.concatenate([g for _, _, g, _ in seen])
            dist = np.concatenate([d for _, _, _, d in seen])
            ra, rb = self.geom_robot[g1], self.geom_robot[g2]
            both = (ra >= 0) & (rb >= 0) & (ra != rb)
            np.minimum.at(deep_p, (at[both], np.minimum(ra, rb)[both], np.maximum(ra, rb)[both]), dist[both])
            ka, kb = self.geom_obstacle[g1], self.geom_obstacle[g2]
            hit = ((ra >= 0) & (kb >= 0)) | ((rb >= 0) & (ka >= 0))
            np.minimum.at(deep_w, (at[hit], np.maximum(ra, rb)[hit], np.maximum(ka, kb)[hit]), dist[hit])
        deep_w = deep_w[:, :, :m]
        apart = round(APART / self.dt)
        steps = np.arange(S).reshape(S, 1, 1)
        never = -(apart + 2 * S + 2)        # a last touch so long ago that nothing is held
        for held, deep, depth in ((held_p, deep_p, pairs), (held_w, deep_w, walls)):
            touch = deep <= 0.0
            # the step each pair last touched at (the block before: −1 − its steps apart since)
            last = np.maximum.accumulate(np.where(touch, steps, never), axis=0)
            last = np.maximum(last, np.where(held >= 0, -1 - held, never))
            on = steps - last <= apart
            depth[on] = np.where(touch[on], -deep[on], 0.0)
            held[:] = np.where(on[-1], S - 1 - last[-1], -1)
        return pairs, walls

    def contacts(self) -> list[tuple[float, FloatArray, FloatArray]]:
        """The contacts since the last call, a block per control period: its start time, then at
        the end of each physics step how deep each robot pair's contact is (S, n, n; the upper
        triangle) and each robot's with each obstacle (S, n, m), m, NaN where they are not in
        contact (0 while it lasts apart). A contact starts when MuJoCo's geoms touch and lasts
        until they have been apart for :data:`APART`."""
        out, self._blocks = self._blocks, []
        return out


def world_for(mission: Mission, model: RobotModel, poses: FloatArray,
              noise_rng: np.random.Generator) -> SimulatedRobots:
    """The simulated world a mission names (``world``), its robots at ``poses`` (n, 3); the
    mission's layout already drawn (its obstacles are the world's)."""
    if mission.world == "mujoco":
        from ..mission.build import build_obstacles

        return MujocoRobots(mission, model, poses, noise_rng, build_obstacles(mission))
    return SimulatedRobots(mission, model, poses, noise_rng)

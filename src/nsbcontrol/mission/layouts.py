"""Layouts drawn from the seed: families of obstacles a mission names and a study sweeps.

A mission's ``layout:`` lists families (one key each, a registered family); every run draws its
obstacles from its own random stream, so a seed gives one layout and a study over seeds sweeps
many. The drawn obstacles join the mission's own (``resolve_layout``): the run's resolved
``mission.yaml`` lists them as plain obstacles, so running that file repeats the run exactly.
A numeric parameter written as ``[low, high]`` is drawn uniformly per run.

Families: ``discs`` (discs scattered in a region, no two closer than a gap), ``polygons`` (convex
polygons scattered so), ``wall_gap`` (a wall across a region with one gap), ``pocket`` (a cup, an
L or a wedge opening towards a direction), ``corridor`` (two parallel walls).
"""

from __future__ import annotations

from typing import Annotated, Any, ClassVar, Literal

import numpy as np
from pydantic import Field, model_validator

from ..errors import MissionError
from ..registry import LAYOUTS, register_layout
from ..spec import XY, FieldIssue, Finite, NonNegative, OneOf, Positive, Strict

#: How many times a jammed placement of discs starts again before the layout is refused.
RESTARTS = 50
#: A number, or [low, high] drawn uniformly for each run.
Ranged = Finite | Annotated[list[Finite], Field(min_length=2, max_length=2)]


def draw(value: Ranged, rng: np.random.Generator) -> float:
    """``value``, or a uniform draw in [low, high]."""
    if isinstance(value, list):
        lo, hi = value
        return float(rng.uniform(lo, hi)) if hi > lo else float(lo)
    return float(value)


def _check_range(value: Ranged, loc: str) -> None:
    if isinstance(value, list) and value[1] < value[0]:
        raise FieldIssue((loc,), f"[low, high] with low <= high, got {value}")


class Family:
    """A layout family: its ``kind`` (the key in ``layout:``), its ``Spec``, and ``generate(spec,
    rng)``, the obstacles it draws as mission-file entries. The registry builds a family's entry
    as its spec itself."""

    kind: str
    Spec: type[Strict]

    @classmethod
    def from_spec(cls, spec: Any) -> Any:
        return spec



class Ranges(Strict):
    """A spec whose ranged fields (``ranged``) must read [low, high] with low <= high."""

    ranged: ClassVar[tuple[str, ...]] = ()

    @model_validator(mode="after")
    def _ranges(self) -> Ranges:
        for name in self.ranged:
            _check_range(getattr(self, name), name)
        return self



class Region(Ranges):
    region: tuple[XY, XY] = Field(description="[[x_min, y_min], [x_max, y_max]] the family lies in, m.")

    @model_validator(mode="after")
    def _box(self) -> Region:
        (x0, y0), (x1, y1) = self.region
        if not (x1 > x0 and y1 > y0):
            raise FieldIssue(("region",), "must be [[x_min, y_min], [x_max, y_max]] with max > min")
        return self


# -- discs --------------------------------------------------------------------------------------
class DiscsSpec(Region):
    ranged: ClassVar[tuple[str, ...]] = ("radius",)

    count: Annotated[int, Field(strict=True, ge=1, le=10_000)] = Field(description="How many discs.")
    radius: Ranged = Field(0.05, description="Disc radius (or [low, high] per disc), m.")
    gap: NonNegative = Field(0.32, description="The narrowest free gap between two discs, m.")



@register_layout
class Discs(Family):
    """``count`` discs uniformly in ``region``, each pair ``gap`` apart at least (rejection sampling)."""

    kind = "discs"
    Spec = DiscsSpec


    @staticmethod
    def generate(spec: DiscsSpec, rng: np.random.Generator) -> list[dict[str, Any]]:
        return [{"circle": {"center": [x, y], "radius": r}}
                for x, y, r in _scatter(spec.region, spec.count, spec.radius, spec.gap, rng, "discs")]


def _scatter(region: tuple[XY, XY], count: int, radius: Ranged, gap: float, rng: np.random.Generator,
             what: str) -> list[tuple[float, float, float]]:
    """``count`` discs (x, y, r) uniformly in ``region``, each pair ``gap`` apart at least
    (rejection sampling; r drawn from ``radius`` per disc); ``what`` names them in the refusal."""
    (x0, y0), (x1, y1) = region
    # random sequential placement jams at high densities: start again (from the same stream,
    # so a seed still gives one layout) rather than give up
    best: list[tuple[float, float, float]] = []
    for _ in range(RESTARTS):
        placed: list[tuple[float, float, float]] = []
        for _ in range(50 * count + 50):
            if len(placed) == count:
                break
            r = draw(radius, rng)
            lo = (min(x0 + r, (x0 + x1) / 2), min(y0 + r, (y0 + y1) / 2))
            hi = (max(x1 - r, (x0 + x1) / 2), max(y1 - r, (y0 + y1) / 2))
            c = rng.uniform(lo, hi)
            if all(np.hypot(c[0] - q[0], c[1] - q[1]) - r - q[2] >= gap for q in placed):
                placed.append((float(c[0]), float(c[1]), r))
        if len(placed) > len(best):
            best = placed
        if len(best) == count:
            return best
    raise MissionError(f"could place only {len(best)} of {count} {what} {gap:g} m apart "
                       f"in the region in {RESTARTS} tries; enlarge it, or lower count or gap",
                       field=f"layout.{what}")


# -- polygons -----------------------------------------------------------------------------------
class PolygonsSpec(Region):
    ranged: ClassVar[tuple[str, ...]] = ("size", "sides")

    count: Annotated[int, Field(strict=True, ge=1, le=10_000)] = Field(description="How many polygons.")
    size: Ranged = Field(0.08, description="Each polygon's circumradius (or [low, high] per polygon), m.")
    sides: Ranged = Field([3.0, 6.0], description="Each polygon's number of sides (or [low, high], whole "
                          "numbers, per polygon), 3 to 12.")
    gap: NonNegative = Field(0.32, description="The narrowest free gap between two polygons' "
                             "circumscribed circles (their boundaries are at least this far apart), m.")

    @model_validator(mode="after")
    def _sides(self) -> PolygonsSpec:
        for k in (self.sides if isinstance(self.sides, list) else [self.sides]):
            if k != int(k) or not 3 <= k <= 12:
                raise FieldIssue(("sides",), f"whole numbers from 3 to 12, got {self.sides}")
        if min(self.size if isinstance(self.size, list) else [self.size]) <= 0:
            raise FieldIssue(("size",), f"a circumradius > 0 m, got {self.size}")
        return self


@register_layout
class Polygons(Family):
    """``count`` convex polygons scattered in ``region`` as discs (their circumscribed circles,
    ``gap`` apart at least); each has ``sides`` vertices on its circle, turned at random, each
    vertex up to a third of its share of the circle off the regular place (so no two meet)."""

    kind = "polygons"
    Spec = PolygonsSpec

    @staticmethod
    def generate(spec: PolygonsSpec, rng: np.random.Generator) -> list[dict[str, Any]]:
        out: list[dict[str, Any]] = []
        for x, y, r in _scatter(spec.region, spec.count, spec.size, spec.gap, rng, "polygons"):
            lo, hi = (spec.sides if isinstance(spec.sides, list) else [spec.sides, spec.sides])
            k = int(rng.integers(int(lo), int(hi) + 1))
            share = 2 * np.pi / k
            angles = rng.uniform() * share + share * (np.arange(k) + rng.uniform(-1 / 3, 1 / 3, k))
            out.append({"polygon": [[float(x + r * np.cos(a)), float(y + r * np.sin(a))] for a in angles]})
        return out


# -- a wall with a gap --------------------------------------------------------------------------
class WallGapSpec(Region):
    ranged: ClassVar[tuple[str, ...]] = ("y", "width", "at")

    y: Ranged = Field(description="Where the wall runs across the region (a horizontal line), m.")
    width: Ranged = Field(0.4, description="The gap's width, m.")
    at: Ranged = Field([0.2, 0.8], description="The gap's centre along the wall, as a fraction of the region's width.")



@register_layout
class WallGap(Family):
    """A wall across ``region`` at height ``y``, from its left side to its right, with one gap."""

    kind = "wall_gap"
    Spec = WallGapSpec


    @staticmethod
    def generate(spec: WallGapSpec, rng: np.random.Generator) -> list[dict[str, Any]]:
        (x0, _), (x1, _) = spec.region
        y, width = draw(spec.y, rng), draw(spec.width, rng)
        centre = x0 + draw(spec.at, rng) * (x1 - x0)
        a, b = max(x0, centre - width / 2), min(x1, centre + width / 2)
        out = []
        if a > x0:
            out.append({"segment": [[x0, y], [a, y]]})
        if b < x1:
            out.append({"segment": [[b, y], [x1, y]]})
        return out


# -- pockets ------------------------------------------------------------------------------------
class PocketSpec(Ranges):
    ranged: ClassVar[tuple[str, ...]] = ("width", "depth", "facing_deg")

    shape: Literal["cup", "L", "wedge"] = Field("cup", description="A cup (three sides), an L or a wedge (∧).")
    center: tuple[Ranged, Ranged] = Field(description="Where the pocket's inside is, m (each coordinate or a range).")
    width: Ranged = Field(0.6, description="Opening width, m.")
    depth: Ranged = Field(0.4, description="Depth, m.")
    facing_deg: Ranged = Field(-90.0, description="Where the opening faces, deg (-90: towards -y).")



@register_layout
class Pocket(Family):
    """A pocket on the way: its walls as one polyline, open towards ``facing_deg``."""

    kind = "pocket"
    Spec = PocketSpec


    @staticmethod
    def generate(spec: PocketSpec, rng: np.random.Generator) -> list[dict[str, Any]]:
        cx, cy = draw(spec.center[0], rng), draw(spec.center[1], rng)
        w, dp = draw(spec.width, rng), draw(spec.depth, rng)
        phi = np.deg2rad(draw(spec.facing_deg, rng))
        # in the pocket's frame the opening faces +x: the back wall at x = -depth/2
        if spec.shape == "cup":
            local = [(dp / 2, w / 2), (-dp / 2, w / 2), (-dp / 2, -w / 2), (dp / 2, -w / 2)]
        elif spec.shape == "L":
            local = [(dp / 2, w / 2), (-dp / 2, w / 2), (-dp / 2, -w / 2)]
        else:
            local = [(dp / 2, w / 2), (-dp / 2, 0.0), (dp / 2, -w / 2)]
        c, s = np.cos(phi), np.sin(phi)
        pts = [[float(cx + c * x - s * y), float(cy + s * x + c * y)] for x, y in local]
        return [{"polyline": pts}]


# -- a corridor ---------------------------------------------------------------------------------
class CorridorSpec(Ranges):
    ranged: ClassVar[tuple[str, ...]] = ("width", "angle_deg")

    start: XY = Field(description="The corridor's entry (its centre line starts here), m.")
    length: Positive = Field(description="Length, m.")
    width: Ranged = Field(0.5, description="Free width between the walls, m.")
    angle_deg: Ranged = Field(90.0, description="Direction of the centre line, deg.")



@register_layout
class Corridor(Family):
    """Two parallel walls ``width`` apart along a centre line from ``start``."""

    kind = "corridor"
    Spec = CorridorSpec


    @staticmethod
    def generate(spec: CorridorSpec, rng: np.random.Generator) -> list[dict[str, Any]]:
        w, phi = draw(spec.width, rng), np.deg2rad(draw(spec.angle_deg, rng))
        (x, y), L = spec.start, spec.length
        ux, uy = np.cos(phi), np.sin(phi)
        nx, ny = -uy * w / 2, ux * w / 2
        return [{"segment": [[x + sx * nx, y + sx * ny], [x + sx * nx + L * ux, y + sx * ny + L * uy]]}
                for sx in (1.0, -1.0)]


class LayoutSpec(OneOf):
    """One layout family: exactly one key, a registered family (discs, polygons, wall_gap, pocket,
    corridor)."""

    registry = LAYOUTS


def generate(layout: list[LayoutSpec], rng: np.random.Generator) -> list[dict[str, Any]]:
    """The obstacles (as mission-file entries) of ``layout``'s families, drawn from ``rng`` in order."""
    out: list[dict[str, Any]] = []
    for entry in layout:
        family = LAYOUTS.get(entry.kind).target
        out += family.generate(entry.spec, rng)
    return out

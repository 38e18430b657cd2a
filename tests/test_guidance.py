"""Layouts drawn from the seed, free space and the feasibility of a mission, against closed forms."""

from __future__ import annotations

import copy
from dataclasses import replace
from pathlib import Path
from typing import Any

import numpy as np
import pytest

from nsbcontrol import simulate
from nsbcontrol.control.guidance import FreeSpace
from nsbcontrol.control.guidance.feasibility import check
from nsbcontrol.mission import load_example, parse_mission
from nsbcontrol.mission.build import build_obstacles, resolve_layout, run_streams
from nsbcontrol.obstacles import Segment
from nsbcontrol.sim.result import start_poses

from .test_missions import nsb_here

ARENA = [[-0.4, -0.2], [2.0, 2.4]]


def _paper(**changes: Any) -> dict[str, Any]:
    m = load_example("paper").model_dump(mode="json")
    m.update(copy.deepcopy(changes))
    return m


def _walled(width: float | list[float], at: float = 0.5) -> dict[str, Any]:
    """The paper's team behind a wall across an arena, with one gap of ``width`` centred at ``at``."""
    m = _paper(obstacles=[], layout=[{"wall_gap": {"region": ARENA, "y": 1.05, "width": width, "at": at}}])
    m["tasks"].insert(0, {"arena": {"min": ARENA[0], "max": ARENA[1]}})
    return m


@pytest.mark.parametrize("width", [0.3, 0.5, 0.8])
def test_the_widest_way_through_a_gap_keeps_half_its_width(width: float) -> None:
    """Between two points on either side of a wall, the widest way passes the gap at its middle:
    its narrowest clearance is half the gap (to the grid's resolution)."""
    h = 0.01
    wall = (Segment((-1.5, 0.0), (-width / 2, 0.0)), Segment((width / 2, 0.0), (1.5, 0.0)))
    space = FreeSpace.build(wall, (-1.5, -1.5), (1.5, 1.5), h, box=((-1.5, -1.5), (1.5, 1.5)))
    # both ends 0.7 m from everything: the gap is the narrowest place
    (way,) = space.widest_ways(space.cell((0.0, 0.8)), [space.cell((0.0, -0.8))])
    assert way.clearance == pytest.approx(width / 2, abs=h)
    assert abs(way.at[1]) <= h and abs(way.at[0]) <= width / 2    # in the gap


@pytest.mark.parametrize("width", [0.3, 0.5, 0.8])
def test_the_narrowest_way_by_thresholds_is_the_spanning_trees(width: float) -> None:
    """Through a gap in a wall turned off the grid's axes (no two cells of the same clearance):
    the thresholds give the tree's narrowest way, half the gap, in it; with an end nearer the
    wall than that, the end itself; asked for more than the gap keeps, they leave it to the tree."""
    h = 0.01
    turn = np.array([[np.cos(0.1), -np.sin(0.1)], [np.sin(0.1), np.cos(0.1)]])
    wall = (Segment(turn @ (-1.5, 0.0), turn @ (-width / 2, 0.0)), Segment(turn @ (width / 2, 0.0), turn @ (1.5, 0.0)))
    space = FreeSpace.build(wall, (-1.5, -1.5), (1.5, 1.5), h, box=((-1.5, -1.5), (1.5, 1.5)))
    root, cells = space.cell((0.0, 0.8)), [space.cell((0.3, -0.8)), space.cell((-0.2, -0.6))]
    found = space.narrowest_way(root, cells, width / 2 - 2 * h)
    assert found == min(space.widest_ways(root, cells), key=lambda w: w.clearance)
    assert found is not None and found.clearance == pytest.approx(width / 2, abs=h)
    assert np.hypot(*found.at) < width / 2          # in the gap, between its two ends
    near = space.cell(turn @ (1.0, -0.1))           # 0.1 m from the wall
    found = space.narrowest_way(root, [*cells, near], 0.05)
    assert found == min(space.widest_ways(root, [*cells, near]), key=lambda w: w.clearance)
    assert found is not None and found.at == space.point(near)
    assert space.narrowest_way(root, cells, width / 2 + 2 * h) is None


@pytest.mark.parametrize("levels", [None, 6, 3])
def test_the_narrowest_way_by_thresholds_agrees_with_the_tree_on_random_fields(levels: int | None) -> None:
    """On random clearance fields (smooth, so with rooms and gaps; ``levels``: rounded to that
    many values, so that many cells tie) the thresholds give the tree's first narrowest way
    exactly, or leave it to the tree, which they do only where cells tie; where a cell is cut
    off at d they leave it to the tree, which names it."""
    from scipy.ndimage import gaussian_filter

    rng = np.random.default_rng(11)
    answered = 0
    for _ in range(60):
        field = gaussian_filter(rng.normal(size=(40, 50)), 3.0)
        field = (field - field.min()) / np.ptp(field)
        if levels is not None:
            field = np.round(field * levels) / levels
        space = FreeSpace(np.zeros(2), 0.01, field)
        pick = rng.integers(0, [40, 50], size=(5, 2))
        root, cells = (int(pick[0, 0]), int(pick[0, 1])), [(int(r), int(k)) for r, k in pick[1:]]
        ways = space.widest_ways(root, cells)
        tree = min(ways, key=lambda w: w.clearance)
        d = float(rng.uniform(0.0, 0.6))
        found = space.narrowest_way(root, cells, d)
        ends = [field[root], *(field[c] for c in cells)]
        if min(w.clearance for w in ways) < d or min(ends) < d:
            assert found is None
            continue
        if found is None:
            assert levels is not None     # only a tie leaves it to the tree
        else:
            answered += 1
            assert found == tree
    assert answered >= 10


def test_a_point_sealed_off_has_no_way() -> None:
    box = ((0.0, 0.0), (1.0, 1.0))
    wall = (Segment((0.0, 0.5), (1.0, 0.5)),)
    space = FreeSpace.build(wall, (0.0, 0.0), (1.0, 1.0), 0.02, box=box)
    (way,) = space.widest_ways(space.cell((0.5, 0.8)), [space.cell((0.5, 0.2))])
    assert way.clearance <= 0.0 + 1e-9           # the way crosses the wall


@pytest.mark.parametrize(("width", "feasible"), [(0.2, False), (0.3, False), (0.34, True), (0.6, True)])
def test_a_wall_gap_is_feasible_when_it_leaves_d_on_both_sides(width: float, feasible: bool) -> None:
    """d = 0.16 m: a robot passes a gap at least 2d = 0.32 m wide, and the report names a slot
    beyond the wall when it cannot."""
    m = parse_mission(_walled(width))
    drawn = resolve_layout(m, run_streams(m, None)[3])
    found = check(drawn, start_poses(m))
    assert found.feasible is feasible
    if feasible:
        assert found.narrowest is not None and found.narrowest >= 0.16
    else:
        u = found.unreachable[0]
        assert u.what == "slot" and u.point[1] > 1.05           # a slot beyond the wall
        assert "cut off" in u.why
        assert f"robot {u.robot + 1}'s slot" in found.message()


def test_a_slot_inside_an_obstacle_is_named() -> None:
    m = parse_mission(_paper(obstacles=[{"circle": {"center": [0.8, 1.5], "radius": 0.05}}]))
    found = check(m, start_poses(m))
    assert not found.feasible
    # the middle robot of the line sits on the barycenter target, inside the disc
    assert any(u.what == "slot" and "inside obstacle 1" in u.why and np.allclose(u.point, (0.8, 1.5), atol=1e-9)
               for u in found.unreachable)


def test_a_way_round_a_disc_wider_than_the_team_is_found_beyond_its_rim() -> None:
    # two robots below a disc of radius 1 m, their slots above it: the way round it passes beyond
    # its rim, 1.16 m from its centre, which the grid must hold
    m = _paper(obstacles=[{"circle": {"center": [0.15, 1.5], "radius": 1.0}}], events=[])
    m["robots"] = {**m["robots"], "count": 2, "initial": {"poses": [[0.0, 0.0, 90.0], [0.3, 0.0, 90.0]]}}
    m["tasks"][1]["barycenter"]["target"] = [0.15, 3.0]
    m["tasks"][2]["rigid_formation"]["shape"]["line"] = {"spacing": 0.3, "angle_deg": 0.0}
    mission = parse_mission(m)
    found = check(mission, start_poses(mission))
    assert found.feasible, found.message()
    assert found.narrowest is not None and found.narrowest >= 0.16


def test_every_shipped_mission_is_feasible() -> None:
    from nsbcontrol.mission import example_names

    for name in example_names():
        if name == "grid_10000":
            continue
        m = load_example(name)
        drawn = resolve_layout(m, run_streams(m, None)[3])
        assert check(drawn, start_poses(m)).feasible, name


def test_discs_keep_their_gap_and_count_in_their_region_and_follow_the_seed() -> None:
    region = [[-0.2, 0.8], [1.8, 1.4]]
    m = parse_mission(_paper(obstacles=[], layout=[{"discs": {"region": region, "count": 6,
                                                              "radius": [0.03, 0.06], "gap": 0.2}}]))
    layouts = []
    for seed in (0, 0, 1):
        ms = m.model_copy(update={"seed": seed})
        drawn = build_obstacles(resolve_layout(ms, run_streams(ms, None)[3]))
        assert len(drawn) == 6
        c = np.array([ob.center for ob in drawn])
        r = np.array([ob.radius for ob in drawn])
        assert (c - r[:, None] >= np.array(region[0]) - 1e-12).all()
        assert (c + r[:, None] <= np.array(region[1]) + 1e-12).all()
        assert ((r >= 0.03) & (r <= 0.06)).all()
        gaps = np.hypot(*(c[:, None] - c[None]).transpose(2, 0, 1)) - r[:, None] - r[None]
        np.fill_diagonal(gaps, np.inf)
        assert gaps.min() >= 0.2
        layouts.append(c)
    assert np.array_equal(layouts[0], layouts[1]) and not np.array_equal(layouts[0], layouts[2])


def test_polygons_are_convex_keep_their_gap_and_sides_in_their_region_and_follow_the_seed() -> None:
    from nsbcontrol.obstacles import ObstacleField

    region = [[-0.2, 0.8], [1.8, 1.4]]
    m = parse_mission(_paper(obstacles=[], layout=[{"polygons": {"region": region, "count": 5, "size": [0.05, 0.09],
                                                                 "sides": [3, 6], "gap": 0.2}}]))
    layouts, sides = [], set()
    for seed in (0, 0, 1, 2, 3):
        ms = m.model_copy(update={"seed": seed})
        drawn = build_obstacles(resolve_layout(ms, run_streams(ms, None)[3]))
        assert len(drawn) == 5
        for ob in drawn:
            v = np.asarray(ob.vertices)
            sides.add(len(v))
            assert 3 <= len(v) <= 6
            assert (v >= np.array(region[0]) - 1e-12).all() and (v <= np.array(region[1]) + 1e-12).all()
            e = np.roll(v, -1, axis=0) - v                     # convex: every turn the same way
            turns = e[:, 0] * np.roll(e, -1, axis=0)[:, 1] - e[:, 1] * np.roll(e, -1, axis=0)[:, 0]
            assert (turns > 0).all() or (turns < 0).all()
            # every vertex on one circle (the circumcentre of the first three) of the drawn size
            (ax, ay), (bx, by), (cx, cy) = v[:3]
            k = 2 * (ax * (by - cy) + bx * (cy - ay) + cx * (ay - by))
            centre = np.array([((ax**2 + ay**2) * (by - cy) + (bx**2 + by**2) * (cy - ay) + (cx**2 + cy**2) * (ay - by)) / k,
                               ((ax**2 + ay**2) * (cx - bx) + (bx**2 + by**2) * (ax - cx) + (cx**2 + cy**2) * (bx - ax)) / k])
            radii = np.hypot(*(v - centre).T)
            assert np.allclose(radii, radii[0], rtol=1e-9) and 0.05 - 1e-9 <= radii[0] <= 0.09 + 1e-9
        # no two polygons' boundaries closer than the gap (their circles are at least that apart)
        field = ObstacleField(drawn)
        for k, ob in enumerate(drawn):
            others = [j for j in range(5) if j != k]
            edge = np.asarray(ob.vertices)
            pts = np.concatenate([edge + t * (np.roll(edge, -1, axis=0) - edge) for t in np.linspace(0, 1, 20)])
            assert field.distances(pts)[:, others].min() >= 0.2 - 1e-9
        layouts.append(np.asarray(drawn[0].vertices))
    assert np.array_equal(layouts[0], layouts[1]) and not np.array_equal(layouts[0], layouts[2])
    assert len(sides) >= 3                                    # the sides are drawn per polygon


def test_a_wall_gap_spans_its_region_with_a_gap_of_the_drawn_width() -> None:
    m = parse_mission(_walled([0.35, 0.45]))       # a range: drawn per run
    for seed in range(5):
        ms = m.model_copy(update={"seed": seed})
        a, b = build_obstacles(resolve_layout(ms, run_streams(ms, None)[3]))
        (x0, _), (ax, _) = a.vertices
        (bx, _), (x1, _) = b.vertices
        assert (x0, x1) == (ARENA[0][0], ARENA[1][0])
        assert 0.35 <= bx - ax <= 0.45


@pytest.mark.parametrize("shape", ["cup", "L", "wedge"])
def test_a_pocket_opens_towards_its_facing(shape: str) -> None:
    m = parse_mission(_paper(obstacles=[], layout=[{"pocket": {"shape": shape, "center": [0.8, 1.0], "width": 0.6,
                                                               "depth": 0.4, "facing_deg": -90.0}}]))
    (pocket,) = build_obstacles(resolve_layout(m, run_streams(m, None)[3]))
    v = pocket.vertices
    # the open ends are depth/2 towards the facing (-y) from the centre, the back the other way
    assert np.allclose(v[0], (0.8 + 0.3, 1.0 - 0.2)) or np.allclose(v[0], (0.8 - 0.3, 1.0 - 0.2))
    assert v[:, 1].max() == pytest.approx(1.2)


def test_a_runs_resolved_mission_repeats_the_run_and_records_its_feasibility() -> None:
    m = parse_mission(_paper(obstacles=[], duration=6.0, events=[],
                             layout=[{"discs": {"region": [[-0.2, 0.9], [1.8, 1.3]], "count": 4, "gap": 0.3}}]))
    first = simulate(m)
    assert first.mission.layout == [] and len(first.mission.obstacles) == 4
    again = simulate(first.mission)
    assert np.array_equal(first.log.pose, again.log.pose)
    assert first.summary.feasibility["feasible"] in (True, False)
    assert first.summary.feasibility == again.summary.feasibility
    # the batched engine draws the same layout as the stepped one
    loop = simulate(m, engine="loop")
    assert first.engine == "batch"
    assert [o.model_dump() for o in loop.mission.obstacles] == [o.model_dump() for o in first.mission.obstacles]
    assert np.allclose(loop.log.pose, first.log.pose, atol=1e-9)


def test_a_generator_passed_in_draws_one_layout_whichever_engine_runs() -> None:
    m = parse_mission(_paper(obstacles=[], duration=2.0, events=[],
                             layout=[{"discs": {"region": [[-0.2, 0.9], [1.8, 1.3]], "count": 3, "gap": 0.3}}]))
    runs = [simulate(m, np.random.default_rng(42), engine=e) for e in ("batch", "loop")]
    assert runs[0].mission.obstacles == runs[1].mission.obstacles
    assert runs[0].mission.obstacles != simulate(m).mission.obstacles


def test_nsb_validate_names_the_unreachable_slot_and_exits_1(tmp_path: Path,
                                                             capsys: pytest.CaptureFixture[str]) -> None:
    import yaml

    path = tmp_path / "walled.yaml"
    path.write_text(yaml.safe_dump(_walled(0.2)))
    code, out, _ = nsb_here(capsys, "validate", str(path))
    out = " ".join(out.split())          # the console wraps long lines
    assert code == 1
    assert "infeasible with clearance d = 0.16 m" in out and "slot in phase" in out
    assert "2 drawn from the layout" in out
    path.write_text(yaml.safe_dump(_walled(0.5)))
    code, out, _ = nsb_here(capsys, "validate", str(path))
    assert code == 0 and "feasible with clearance d = 0.16 m" in " ".join(out.split())


def test_a_study_counts_infeasible_runs_apart_from_its_success_rate() -> None:
    from nsbcontrol import study

    base = _walled(0.5)
    base.update(duration=4.0, events=[])
    m = parse_mission(base)
    result = study(m, [0, 1, 2], ["layout.0.wall_gap.width=0.2,0.5"], workers=0, report=False)
    narrow, wide = result.stats
    assert (narrow["infeasible_runs"], narrow["runs"]) == (3, 0)      # none judged: none feasible
    assert (wide["infeasible_runs"], wide["runs"]) == (0, 3)
    table = result.table
    assert table.loc[table["set.layout.0.wall_gap.width"] == 0.2, "feasible"].eq(False).all()
    assert (table.loc[table["set.layout.0.wall_gap.width"] == 0.5, "narrowest_way"] >= 0.16).all()


# -- geodesic references --------------------------------------------------------------------------
def test_a_stall_is_a_window_of_large_errors_that_barely_fall() -> None:
    from nsbcontrol.control.guidance.geodesic import StallRule, first_stall, stalled

    rule = StallRule(window=4, error=0.05, progress=0.02, motion=0.05)
    moving = np.array([[0.5], [0.4], [0.3], [0.2]])           # falls 0.3 over the window
    stuck = np.array([[0.2], [0.195], [0.19], [0.185]])       # falls 0.015
    near = np.array([[0.06], [0.05], [0.049], [0.049]])       # below the error at the end
    still = np.zeros((4, 1, 2))
    sliding = np.zeros((4, 1, 2))
    sliding[:, 0, 0] = [0.0, 0.03, 0.06, 0.09]                # moves 9 cm along a wall
    assert stalled(stuck, still, rule)[0]
    assert not stalled(moving, still, rule)[0] and not stalled(near, still, rule)[0]
    assert not stalled(stuck, sliding, rule)[0]                 # it moves: not a stall
    assert not stalled(stuck[:3], still[:3], rule)[0]           # shorter than the window
    errors = np.vstack([moving, stuck, stuck])
    positions = np.zeros((len(errors), 1, 2))
    phase = np.zeros(len(errors), dtype=np.int64)
    # windows ending before 7 still hold part of the fall from 0.5; the one of steps 3-6 does not
    assert first_stall(errors, positions, phase, rule) == 7
    phase[6:] = 1                                              # a new phase at 6 starts the count again
    assert first_stall(errors, positions, phase, rule) == 10


def test_a_guided_robot_is_led_through_the_gap_not_into_the_wall() -> None:
    from nsbcontrol.control.guidance.geodesic import Guide

    wall = (Segment((-1.0, 1.0), (0.6, 1.0)), Segment((1.0, 1.0), (2.0, 1.0)))      # gap 0.6–1.0
    guide = Guide(wall, 0.16, box=((-1.0, 0.0), (2.0, 2.0)))
    guide.guided[0] = (0.0, 1.6)                   # its slot straight above it, beyond the wall
    p = np.array([0.0, 0.8])
    ref = guide.reference(0, p, np.array([[0.0, 0.8], [0.0, 1.6]]))
    assert ref is not None
    assert ref[0] > p[0] + 0.1                     # it heads sideways, towards the gap
    assert np.hypot(*(ref - p)) <= 0.25 + 0.05     # about look_ahead ahead
    # following the references walks through the gap to the slot, clear of the wall
    path = [p]
    for _ in range(60):
        q = guide.reference(0, path[-1], np.array([[0.0, 0.8], [0.0, 1.6]]))
        assert q is not None
        path.append(q)
        if np.allclose(q, (0.0, 1.6)):
            break
    pts = np.array(path)
    assert np.allclose(pts[-1], (0.0, 1.6))
    crossing = pts[np.argmin(np.abs(pts[:, 1] - 1.0))]
    assert 0.6 + 0.16 - 0.03 <= crossing[0] <= 1.0 - 0.16 + 0.03


def test_without_a_stall_guidance_changes_nothing() -> None:
    m = load_example("paper")
    on = simulate(m, engine="loop")
    off = simulate(parse_mission(_paper(controller={"law": "safe", "guidance": "none"})), engine="loop")
    assert np.array_equal(on.log.pose, off.log.pose)


@pytest.mark.parametrize("seed", [0, 1])
def test_guidance_takes_the_team_through_a_wall_gap_the_safe_law_alone_cannot_pass(seed: int) -> None:
    base = _walled(0.4)
    base.update(seed=seed, events=[], duration=60.0)
    base["metrics"] = {"success": {"phase_time_limits": [60.0]}}
    guided = simulate(parse_mission(base))
    base["controller"] = {"law": "safe", "guidance": "none"}
    alone = simulate(parse_mission(base))
    assert guided.summary.feasibility["feasible"]
    assert guided.summary.judge(guided.mission)[0], guided.summary.judge(guided.mission)
    assert guided.summary.contacts.count == 0
    assert not alone.summary.judge(alone.mission)[0]      # today's law parks under the wall


@pytest.mark.parametrize("name", ["wall_gap", "cup", "discs", "polygons", "mixed", "boulder"])
def test_the_layout_missions_are_feasible_at_their_seed_and_succeed(name: str) -> None:
    m = load_example(name)
    drawn = resolve_layout(m, run_streams(m, None)[3])
    assert check(drawn, start_poses(m)).feasible
    r = simulate(m)
    assert r.summary.feasibility["feasible"] and len(r.mission.obstacles) >= 1
    assert r.summary.judge(m)[0], r.summary.judge(m)
    assert r.summary.contacts.count == 0


def _gap_guide() -> Any:
    from nsbcontrol.control.guidance.geodesic import Guide

    wall = (Segment((-1.0, 1.0), (0.6, 1.0)), Segment((1.0, 1.0), (2.0, 1.0)))      # gap 0.6–1.0
    return Guide(wall, 0.16, box=((-1.0, 0.0), (2.0, 2.0)))


def test_a_robot_pressed_into_a_narrow_corridor_is_led_out_of_its_open_end_not_through_a_wall() -> None:
    from nsbcontrol.control.guidance.geodesic import Guide

    # a corridor 0.24 m wide (narrower than 2d: no cell in it is free) open only at x = 0.3; the
    # free space is nearest straight through either wall, 0.3 m away, but the way must go right
    walls = (Segment((-1.0, 1.0), (0.6, 1.0)), Segment((-1.0, 0.76), (0.3, 0.76)),
             Segment((-1.0, 0.76), (-1.0, 1.0)))
    guide = Guide(walls, 0.16, box=((-1.5, 0.0), (1.5, 2.0)))
    slot = np.array([-0.5, 1.4])
    guide.guided[0] = (float(slot[0]), float(slot[1]))
    around = np.array([[-0.5, 0.88], slot])
    q = np.array([-0.5, 0.88])
    for _ in range(40):
        nxt = guide.reference(0, q, around)
        assert nxt is not None
        assert 0.76 < nxt[1] < 1.0 or nxt[0] > 0.3          # within the corridor until its end
        q = nxt
        if q[0] > 0.3 + 0.16:
            break
    assert q[0] > 0.3 + 0.16
    assert guide.detour(np.array([-0.5, 0.88]), slot, around) > 10      # its way out is through the tight part


def test_a_detour_is_the_free_way_over_the_straight_one() -> None:
    guide = _gap_guide()
    around = np.array([[0.0, 0.8], [0.0, 1.2]])
    p, slot = np.array([0.0, 0.8]), np.array([0.0, 1.2])
    # the way crosses y = 1 in the gap, at least d + margin from its edge at x = 0.6: no shorter
    # than the two straight legs to (0.78, 1); and no longer than the free way along the grid's
    # axes, out to x = 0.8, up and back (plus a cell at either end)
    low = 2 * np.hypot(0.6 + 0.16 + 0.02, 0.2) / 0.4
    high = (0.8 + 0.4 + 0.8 + 2 * 0.02) / 0.4
    assert low * 0.99 <= guide.detour(p, slot, around) <= high
    assert guide.detour(p, np.array([0.3, 0.8]), around) == pytest.approx(1.0, abs=0.1)   # in the open


def test_the_way_round_a_large_disc_runs_through_the_grid_not_off_its_edge() -> None:
    # a disc of radius 1.2 m between a robot and its slot: the grid must hold the disc's rim and
    # the free space round it, not only its centre (a disc's one defining point)
    from nsbcontrol.control.guidance.geodesic import Guide
    from nsbcontrol.obstacles import Circle

    d, r = 0.16, 1.2
    guide = Guide((Circle((0.0, 0.0), r),), d)
    p, slot = np.array([0.0, -1.4]), (0.0, 1.4)
    around = np.array([p, slot])
    space = guide.space(around)
    hi = space.lo + space.h * (np.array(space.clearance.shape[::-1]) - 1)
    assert (space.lo <= -r - 2 * d).all() and (hi >= r + 2 * d).all()
    # the shortest way keeping d + margin off the rim: two tangents to the circle of radius R and
    # the arc between; an 8-neighbour grid's way is at most 8.3 % longer (cos θ + (√2 − 1) sin θ
    # at 22.5°), plus a cell at either end
    R = r + d + guide.margin
    way = 2 * np.sqrt(1.4**2 - R**2) + R * (np.pi - 2 * np.arccos(R / 1.4))
    ratio = guide.detour(p, np.asarray(slot), around)
    assert way / 2.8 <= ratio <= (1.083 * way + 2 * space.h) / 2.8
    assert guide.starts(p, np.asarray(slot), around)        # blocked, and round the rim is long
    guide.guided[0] = slot
    # the references lead round the rim, d + margin off it, to the slot
    q = p.copy()
    for _ in range(100):
        ref = guide.reference(0, q, around)
        assert ref is not None
        assert np.hypot(*ref) - r >= d + guide.margin - 1e-9
        if np.array_equal(ref, slot):
            break
        q = ref
    else:
        raise AssertionError("the references never reached the slot")


def test_a_long_detour_is_guided_from_the_phase_start_a_short_one_is_not() -> None:
    guide = _gap_guide()
    around = np.array([[0.0, 0.8], [0.8, 1.4]])
    slots = np.array([[0.0, 1.2], [0.7, 1.3], [0.3, 0.5]])
    points = np.array([[0.0, 0.8], [0.7, 0.7], [0.0, 0.5]])
    # robot 0 faces the wall far from the gap; robot 1 passes by its edge, a little out of the
    # straight way; robot 2's way is open
    assert guide.blocked(points[0], slots[0], around) and guide.blocked(points[1], slots[1], around)
    assert not guide.blocked(points[2], slots[2], around)
    empty = np.zeros((0, 3))
    guide.update(empty, np.zeros((0, 3, 2)), slots, points, around)
    assert set(guide.guided) == {0}
    # it is let go once its straight way is clear: in the gap, below its slot
    guide.update(np.ones((1, 3)), points[None], slots, np.array([[0.0, 1.1], [0.7, 0.7], [0.0, 0.5]]),
                 around)
    assert set(guide.guided) == {0}
    guide.update(np.ones((1, 3)), points[None], slots, np.array([[0.1, 1.19], [0.7, 0.7], [0.0, 0.5]]),
                 around)
    assert not guide.guided


@pytest.mark.parametrize(("name", "seed"), [("cup", 1), ("cup", 3), ("mixed", 0), ("discs", 3), ("mixed", 8),
                                           ("boulder", 0)])
def test_a_guided_run_on_the_compiled_kernels_is_the_loops_run_bit_for_bit(name: str, seed: int,
                                                                          monkeypatch: pytest.MonkeyPatch) -> None:
    """Whole layout missions (both phases) in which the guide takes robots, lets them go, takes
    them again and has robots make way (in mixed's seed 8, for a robot that stalls unguided), or
    leads the team whole (boulder): the batch runs them on its kernels, the guide stepping between
    calls, and its robots move as the Python loop's, to the bit."""
    from nsbcontrol.control.guidance import geodesic

    made: list[int] = []
    passing: list[int] = []
    real = geodesic.Yield.__init__

    def counted(self: Any, *args: Any, **kwargs: Any) -> None:
        made.append(1)
        real(self, *args, **kwargs)
        if self.passing is not None:
            passing.append(1)

    monkeypatch.setattr(geodesic.Yield, "__init__", counted)
    led: list[int] = []
    lead = geodesic.Guide.update_lead

    def leading(self: Any, *args: Any) -> Any:
        shift = lead(self, *args)
        led.append(shift is not None)
        return shift

    monkeypatch.setattr(geodesic.Guide, "update_lead", leading)
    m = load_example(name).model_copy(update={"seed": seed})
    batch = simulate(m, engine="batch")
    assert batch.engine == "batch"          # on the kernels, not run again on the loop
    yields, steps_led = len(made), sum(led)
    loop = simulate(m, engine="loop")
    assert len(made) == 2 * yields          # the loop's guide made the same ways
    assert sum(led) == 2 * steps_led        # and led the team whole as long
    assert (steps_led > 0) is (name == "boulder")
    for column in ("pose", "measured", "wheels", "phase"):
        np.testing.assert_array_equal(getattr(batch.log, column), getattr(loop.log, column), err_msg=column)
    # the demands and errors come from the compiled fold, the loop's from numpy: equal to rounding
    np.testing.assert_allclose(batch.log.u, loop.log.u, rtol=0, atol=1e-12)
    for level, rec in loop.log.levels.items():
        np.testing.assert_allclose(batch.log.levels[level].robot_error, rec.robot_error, rtol=0, atol=1e-12,
                                   err_msg=level)
        for key, values in rec.values.items():
            np.testing.assert_array_equal(batch.log.levels[level].values[key], values, err_msg=key)
    assert batch.summary.contacts.count == loop.summary.contacts.count
    assert batch.summary.judge(m) == loop.summary.judge(m)
    off = m.model_copy(update={"controller": m.controller.model_copy(update={"guidance": "none"})})
    assert not np.array_equal(simulate(off, engine="batch").log.pose, loop.log.pose)   # the guide acted
    if (name, seed) == ("cup", 1):
        assert yields                       # robots made way
    if (name, seed) == ("mixed", 8):
        assert passing and len(passing) % 2 == 0      # for an unguided robot, in both runs alike


@pytest.mark.parametrize(("name", "seeds"), [("discs", [3, 4, 5]), ("mixed", [0, 8])])
def test_the_draws_of_a_layout_batched_together_are_each_seed_s_loop_run(name: str, seeds: list[int]) -> None:
    """Several seeds of a layout mission in one call: the first draw's plan serves the others with
    their own obstacles, monitor and guide, and each run is the loop's run of its seed, guided or
    not (of discs' seeds 3-5 some need the guide, some do not; mixed's 0 and 8 have robots make
    way), to the bit."""
    from nsbcontrol.sim.batched.planner import simulate_batch

    m = load_example(name)
    batch = simulate_batch(m, seeds)
    guided = []
    for res, seed in zip(batch, seeds, strict=True):
        loop = simulate(m.model_copy(update={"seed": seed}), engine="loop")
        assert len(res.mission.obstacles) == len(loop.mission.obstacles) > len(m.obstacles)
        for column in ("pose", "measured", "wheels", "phase"):
            np.testing.assert_array_equal(getattr(res.log, column), getattr(loop.log, column),
                                          err_msg=f"seed {seed}: {column}")
        np.testing.assert_allclose(res.log.u, loop.log.u, rtol=0, atol=1e-12)
        assert res.summary.judge(res.mission) == loop.summary.judge(loop.mission)
        assert res.summary.feasibility == loop.summary.feasibility
        off = res.mission.model_copy(update={"controller": m.controller.model_copy(update={"guidance": "none"})})
        guided.append(not np.array_equal(simulate(off, engine="batch").log.pose, loop.log.pose))
    assert any(guided) and (name != "discs" or not all(guided))


@pytest.mark.parametrize(("name", "seed", "acts"), [("cup", 0, True), ("paper", 0, False)])
def test_the_batched_engine_gives_the_guided_run_whether_guidance_acts_or_not(name: str, seed: int,
                                                                             acts: bool) -> None:
    m = load_example(name).model_copy(update={"duration": 12.0, "events": []})
    loop = simulate(m, np.random.default_rng(seed), engine="loop")
    batch = simulate(m, np.random.default_rng(seed), engine="batch")
    np.testing.assert_array_equal(batch.log.pose, loop.log.pose)
    off = m.model_copy(update={"controller": m.controller.model_copy(update={"guidance": "none"})})
    alone = simulate(off, np.random.default_rng(seed), engine="batch")
    assert np.array_equal(alone.log.pose, loop.log.pose) is not acts


def test_a_range_written_high_first_is_refused_naming_the_field() -> None:
    from nsbcontrol.errors import MissionError

    bad = _walled([0.5, 0.3])                    # type: ignore[arg-type]
    with pytest.raises(MissionError, match=r"layout.*wall_gap.*width.*low <= high"):
        parse_mission(bad)


# -- slots assigned by distance -------------------------------------------------------------------
def _two_swapped(assign: str) -> dict[str, Any]:
    """Two point robots, each starting beside the other's slot of a 0.6 m line about the origin."""
    return {"duration": 10.0, "seed": 0,
            "timing": {"physics_step": 0.05, "measurement_period": 0.05, "control_period": 0.05},
            "robots": {"model": "point", "count": 2, "initial": {"poses": [[0.35, 0.05], [-0.35, -0.05]]}},
            "sensing": {"noise": {"kind": "none"}},
            "tasks": [{"barycenter": {"target": [0.0, 0.0]}},
                      {"rigid_formation": {"shape": {"line": {"spacing": 0.6}}, "assign": assign}}]}


def test_optimal_slots_are_the_assignment_of_least_total_distance_and_never_cross() -> None:
    from itertools import permutations

    from nsbcontrol.control.controller import MissionController

    m = parse_mission(_paper(tasks=[t for t in _paper()["tasks"] if "rigid_formation" not in t] + [
        {"rigid_formation": {"shape": {"line": {"spacing": 0.3, "angle_deg": -25}}, "assign": "optimal"}}],
        events=[]))
    rng = np.random.default_rng(5)
    for _ in range(20):
        ctrl = MissionController(m)
        points = rng.uniform([0.0, 0.0], [1.6, 1.6], size=(5, 2))
        ctrl.assign_slots(0.0, points)
        slots = ctrl.slot_points(0.0)
        target = np.asarray(m.tasks[-2].spec.target)
        offsets = ctrl.slot_offsets
        best = min(sum(np.hypot(*(points[i] - target - offsets[s])) for i, s in enumerate(perm))
                   for perm in permutations(range(5)))
        assert np.hypot(*(points - slots).T).sum() == pytest.approx(best, rel=1e-12)
        assert sorted(ctrl.slots.tolist()) == list(range(5))
        for i in range(5):
            for k in range(i + 1, 5):
                a, b, c, d = points[i], slots[i], points[k], slots[k]
                def side(p: Any, q: Any, r: Any) -> float:
                    return float(np.sign((q[0] - p[0]) * (r[1] - p[1]) - (q[1] - p[1]) * (r[0] - p[0])))
                crosses = side(a, b, c) * side(a, b, d) < 0 and side(c, d, a) * side(c, d, b) < 0
                assert not crosses


def test_optimal_slots_keep_swapped_robots_from_crossing() -> None:
    fixed = simulate(parse_mission(_two_swapped("fixed")))
    nearest = simulate(parse_mission(_two_swapped("optimal")))
    gap = lambda r: np.hypot(*(r.log.pose[:, 0, :2] - r.log.pose[:, 1, :2]).T).min()   # noqa: E731
    # line offsets put slot 0 at -x: fixed slots send the robots through each other
    np.testing.assert_allclose(fixed.log.pose[-1, :, :2], [[-0.3, 0.0], [0.3, 0.0]], atol=1e-3)
    assert gap(fixed) < 0.2
    np.testing.assert_allclose(nearest.log.pose[-1, :, :2], [[0.3, 0.0], [-0.3, 0.0]], atol=1e-3)
    assert gap(nearest) >= 0.6 - 1e-9


def test_a_permutation_of_optimal_slots_is_refused_naming_the_event() -> None:
    from nsbcontrol.errors import MissionError

    bad = _two_swapped("optimal")
    bad["events"] = [{"at": 5.0, "formation": {"permute": "reverse"}}]
    with pytest.raises(MissionError, match=r"events\[0\]\.formation\.permute: no permutation: "
                                           r"tasks\[1\]\.rigid_formation\.assign is optimal"):
        parse_mission(bad)


def test_each_robot_of_a_decentralized_team_guides_itself_through_the_wall_gap() -> None:
    m = load_example("wall_gap").model_copy(update={"events": [], "duration": 50.0})
    spec = load_example("decentralized_paper").controller.decentralized
    runs = {}
    for guidance in ("geodesic", "none"):
        c = m.controller.model_copy(update={"guidance": guidance, "decentralized": spec})
        mission = m.model_copy(update={"controller": c})
        runs[guidance] = (mission, simulate(mission, np.random.default_rng(0)))
    mission, guided = runs["geodesic"]
    assert guided.summary.judge(mission)[0] and guided.summary.contacts.count == 0
    mission, alone = runs["none"]
    assert not alone.summary.judge(mission)[0]


def test_a_robot_in_the_way_of_a_stalled_guided_robot_makes_way_until_it_has_passed() -> None:
    from nsbcontrol.obstacles import ObstacleField

    guide = _gap_guide()                    # a wall at y = 1 with a gap from x = 0.6 to 1.0
    slot = np.array([0.2, 1.6])
    points = np.array([[0.8, 0.55], [0.8, 1.02]])         # robot 1 stands in the gap
    slots = np.array([slot, [np.nan, np.nan]])
    around = np.vstack([points, slot])
    guide.guided[0] = (0.2, 1.6)
    window = guide.rule.window
    stuck = np.column_stack([np.full(window, 0.3), np.zeros(window)])     # robot 0 stalls
    still = np.zeros((window, 2, 2))
    guide.update(stuck, still, slots, points, around)
    assert set(guide.yielding) == {1} and guide.yielding[1].to == 0
    aside = np.asarray(guide.yielding[1].point)
    way = guide._ahead(guide.guided[0], points[0], around)
    assert np.hypot(*(way - aside).T).min() >= 2 * 0.16
    walls = ObstacleField(list(guide.obstacles)).distances(aside[None, :]).min()
    assert walls >= 0.16 + 0.02 - guide.space(around).h         # free, to the grid's cell
    # robot 0 still short of where robot 1 stood: it keeps making way; through the gap (robot 0
    # let go, its way clear), no longer
    moving = np.column_stack([np.linspace(0.5, 0.3, window), np.zeros(window)])
    guide.update(moving, still, slots, np.array([[0.8, 0.8], aside]), around)
    assert 1 in guide.yielding
    guide.update(moving, still, slots, np.array([[0.75, 1.3], aside]), around)
    assert not guide.yielding
    # nor for longer than yield_steps, if robot 0 never gets there
    guide.guided[0] = (0.2, 1.6)
    guide.update(stuck, still, slots, points, around)
    assert 1 in guide.yielding
    later = np.vstack([stuck] * (1 + guide.yield_steps // window + 1))
    guide.update(later, np.zeros((len(later), 2, 2)), slots, np.array([[0.8, 0.55], aside]), around)
    assert guide.yielding.get(1) is None or guide.yielding[1].until > len(stuck) + guide.yield_steps


def test_robots_settled_in_the_clear_way_of_a_stalled_robot_make_way_and_no_others() -> None:
    from nsbcontrol.control.guidance.geodesic import Guide

    d = 0.2
    guide = Guide((), d, box=((-1.0, -1.0), (2.5, 1.0)))          # no obstacle: nobody is guided
    points = np.array([[0.0, 0.0],      # 0 stalls, its slot 1 m ahead
                       [0.5, 0.02],     # 1 at its slot, in the way
                       [0.5, 0.6],      # 2 at its slot, 0.6 m off the way
                       [0.5, -0.1],     # 3 in the way, but on its way elsewhere
                       [-0.15, 0.05]])  # 4 at its slot, behind robot 0
    slots = points.copy()
    slots[0], slots[3] = [1.0, 0.0], [2.0, -0.8]
    around = np.vstack([points, slots])
    window = guide.pass_window
    errors = np.zeros((window, 5))
    errors[:, 0] = 1.0                  # robot 0 stalls: its error stays at 1 m
    errors[:, 3] = np.linspace(2.2, 2.0, window)
    still = np.repeat(points[None], window, axis=0)
    # stalled for the guide's window, not yet for the longer one: nobody is asked
    short = guide.rule.window
    guide.update(errors[-short:], still[-short:], slots, points, around)
    assert not guide.yielding and not guide.guided
    assert guide.asks_way(np.array([True, False, False, False, False]), points, slots, around)
    guide.update(errors, still, slots, points, around)
    assert not guide.guided
    assert set(guide.yielding) == {1}
    y = guide.yielding[1]
    assert y.to == 0 and y.passing == (1.0, 0.0) and y.until == window + guide.yield_steps
    # 2d + margin across the way (a straight line here, to the grid's cell), on robot 1's side
    h = guide.space(around).h
    assert y.point[1] >= 2 * d + guide.margin - 2 * h and abs(y.point[0] - 0.5) <= 2 * h
    # robot 0 short of where robot 1 stood: it holds; past it by d: it goes back
    moved = points.copy()
    moved[1] = y.point
    moved[0] = [0.45, 0.0]
    guide.update(errors, still, slots, moved, around)
    assert 1 in guide.yielding
    moved[0] = [0.75, 0.0]
    guide.update(errors, still, slots, moved, around)
    assert not guide.yielding
    # a decentralized robot's guide, given its own slot and the team's: the same ask
    own = Guide((), d, box=((-1.0, -1.0), (2.5, 1.0)))
    mine = np.full_like(slots, np.nan)
    mine[0] = slots[0]
    own.update(errors, still, mine, points, around, team=slots)
    assert set(own.yielding) == {1} and own.yielding[1].to == 0 and own.yielding[1].point == y.point
    # robot 1 not at its slot (on its way there): robot 0 waits for it
    away = slots.copy()
    away[1] = [0.5, 0.3]
    assert not guide.asks_way(np.array([True, False, False, False, False]), points, away, around)


def test_circle_100_seed_147_the_robot_outside_the_ring_gets_in_as_the_ring_makes_way() -> None:
    """Seed 147 of circle_100: one robot starts outside the ring its neighbours close 0.19 m apart
    (less than 2d); its straight way to its slot runs along the ring through a robot at its own
    slot, where it parks without guidance. With it, that robot steps aside and lets it in."""
    m = load_example("circle_100").with_changes({"seed": 147})
    guided = simulate(m)
    assert guided.summary.judge(m) == (True, "")
    assert guided.summary.contacts.count == 0
    off = m.with_changes({"controller.guidance": "none"})
    alone = simulate(off)
    assert not alone.summary.judge(off)[0] and alone.summary.contacts.count == 0


def _gap_observer() -> Any:
    """A decentralized pair behind _gap_guide's wall, its messages never lost, and its observer."""
    from nsbcontrol.control.controller import MissionController
    from nsbcontrol.control.decentralized import DistributedObserver
    from nsbcontrol.mission.build import build_model

    m = load_example("decentralized_paper").with_changes({
        "robots.count": 2, "controller.decentralized.communication.loss": 0.0,
        "obstacles": [{"segment": [[-1.0, 1.0], [0.6, 1.0]]}, {"segment": [[1.0, 1.0], [2.0, 1.0]]}]})
    ctrl = MissionController(m, build_model(m.robots))
    points = np.array([[0.8, 0.55], [0.8, 1.02]])         # robot 1 stands in the gap
    obs = DistributedObserver(m.controller.decentralized, ctrl, points, np.random.default_rng(0))
    obs._phase_slots(0.0)
    return obs, points


def test_a_decentralized_robot_makes_way_when_its_message_asks_and_until_the_asker_has_passed() -> None:
    obs, points = _gap_observer()
    slots = np.array([[0.2, 1.6], [1.4, 1.6]])
    around = np.vstack([points, slots])
    window = obs._guides[0].rule.window
    obs._guides[0].guided[0] = (0.2, 1.6)                   # robot 0 guided through the gap, stalled
    obs._history[0] = [(0.3, points[0].copy()) for _ in range(window)]
    obs._guided_stack(0, points[0], slots, points)
    ask = obs._asks[0][1]
    assert set(obs._asks[0]) == {1} and ask.to == 0         # robot 0 asks robot 1, by its own view
    # robot 1 knows nothing of it until the message comes, a delay later
    assert obs._make_way(1, window, slots, points, around) is None
    obs._send(0, np.array([1]), points)
    obs._step += obs.delay
    obs._deliver()
    assert obs._words[1] == {0: ask}
    aside = obs._make_way(1, window, slots, points, around)
    assert aside is not None and np.array_equal(aside, ask.point)
    way = obs._guides[0]._ahead(obs._guides[0].guided[0], points[0], around)
    assert np.hypot(*(way - aside).T).min() >= 2 * 0.16      # off robot 0's way
    # it holds while robot 0 is short of where it stood; once robot 0 is through, it lets go and
    # does not take the same ask again
    assert np.array_equal(obs._make_way(1, window + 1, slots, np.array([[0.8, 0.8], aside]), around), aside)
    assert obs._make_way(1, window + 2, slots, np.array([[0.75, 1.3], aside]), around) is None
    assert obs._make_way(1, window + 3, slots, points, around) is None
    # a new ask, taken, then a message without it: robot 0 has let it go
    again = replace(ask, until=ask.until + 1)
    obs._words[1][0] = again
    assert obs._make_way(1, window + 4, slots, points, around) is not None
    obs._words[1][0] = None
    assert obs._make_way(1, window + 5, slots, points, around) is None
    # nor past the phase's step ``until``
    later = replace(ask, until=window + 10)
    obs._words[1][0] = later
    assert obs._make_way(1, window + 9, slots, points, around) is not None
    assert obs._make_way(1, window + 10, slots, points, around) is None


def test_a_decentralized_robot_declines_an_ask_when_it_is_nearer_its_own_slot_and_ignores_old_phases() -> None:
    obs, points = _gap_observer()
    slots = np.array([[0.2, 1.6], [0.8, 1.3]])
    around = np.vstack([points, slots])
    window = obs._guides[0].rule.window
    obs._guides[0].guided[0] = (0.2, 1.6)
    obs._history[0] = [(0.3, points[0].copy()) for _ in range(window)]
    obs._guided_stack(0, points[0], slots, points)
    ask = obs._asks[0][1]
    # robot 1, guided itself, is 0.3 m from its slot and robot 0 farther from its: robot 1 goes first
    obs._guides[1].guided[1] = (0.8, 1.3)
    obs._words[1][0] = ask
    assert obs._make_way(1, window, slots, points, around) is None
    del obs._guides[1].guided[1]
    assert obs._make_way(1, window, slots, points, around) is not None
    # an ask sent in a phase that has ended when it arrives asks nothing
    obs2, _ = _gap_observer()
    obs2._asks[0] = {1: ask}
    obs2._send(0, np.array([1]), points)
    obs2._phase = 50.0                      # a new phase began while the message was on its way
    obs2._step += obs2.delay
    obs2._deliver()
    assert obs2._words[1] == {0: None}


def test_a_robot_makes_way_only_to_a_place_it_reaches_without_crossing_a_wall() -> None:
    from nsbcontrol.control.guidance.geodesic import Guide

    # the way runs up beside a wall (x = 0.5, from y = 0 to 1); the free place across the way from
    # the blocker (at x ≈ 0.7, on the wall's other side) is refused, the one on its own side taken
    wall = (Segment((0.5, 0.0), (0.5, 1.0)),)
    guide = Guide(wall, 0.16, box=((-1.0, -0.5), (2.0, 2.0)))
    around = np.array([[0.3, -0.3], [0.3, 1.5]])
    ahead = np.column_stack([np.full(30, 0.32), np.linspace(0.0, 0.9, 30)])
    p = np.array([0.33, 0.45])                      # a hair right of the way, so right is tried first
    aside = guide._aside(ahead, 15, p, around)
    assert aside is not None and aside[0] < 0.32 - 2 * 0.16 + 1e-9
    assert not guide._crosses(guide.space(around), p, np.asarray(aside))
    assert guide._crosses(guide.space(around), p, np.array([0.7, 0.45]))


def test_a_points_cell_is_numpys_rounding_and_clipping_of_its_grid_coordinates() -> None:
    """FreeSpace.cell on two Python floats against ``np.clip(np.rint((p − lo) / h), 0, top)``:
    random points inside and far outside the grid, points half a cell apart (ties round to even)
    and infinities."""
    space = FreeSpace(np.array([-1.0, -0.5]), 0.02, np.zeros((160, 170)))
    rng = np.random.default_rng(11)
    points = np.vstack([rng.uniform(-6.0, 6.0, (5000, 2)), -1.0 + 0.02 * (np.arange(40)[:, None] + 0.5) * [1, 1],
                        [[np.inf, -np.inf], [-np.inf, np.inf], [1e300, -1e300]]])
    for p in points:
        q = (p - space.lo) / space.h
        want = (int(np.clip(np.rint(q[1]), 0, 159)), int(np.clip(np.rint(q[0]), 0, 169)))
        assert space.cell(p) == want, p


def _walled_controller() -> Any:
    """The paper's controller behind the wall with a 0.6–1.0 m gap, robot 0 facing the wall far
    from the gap with its slot beyond it (a long detour: guided from the phase's first step)."""
    from nsbcontrol.control.controller import MissionController
    from nsbcontrol.mission.build import build_model

    m = parse_mission(_paper(obstacles=[{"segment": [[-1.0, 1.0], [0.6, 1.0]]},
                                        {"segment": [[1.0, 1.0], [2.0, 1.0]]}], events=[]))
    ctrl = MissionController(m, build_model(m.robots))
    points = ctrl.slot_points(0.0) - [0.0, 0.9]          # every robot 0.9 m below its slot
    points[0] = [ctrl.slot_points(0.0)[0, 0], 0.7]
    return ctrl, points


def test_a_stack_remade_for_new_references_keeps_only_the_tasks_that_do_not_read_them() -> None:
    ctrl, points = _walled_controller()
    before = ctrl.stack()
    n = ctrl.n
    ctrl.guide_step(0.0, points, np.zeros((0, n)), np.zeros((0, n, 2)), True)
    assert ctrl.references and set(ctrl.references) <= set(ctrl.guide.guided)
    after = ctrl.stack()
    fresh = ctrl.build_stack(ctrl.context())          # every task built anew on the same context
    by_name = {task.name: task for task in before}
    for task, new in zip(after, fresh, strict=True):
        assert task.name == new.name
        if task.name == "obstacle_avoidance":
            assert task is by_name[task.name]         # it reads no reference: kept
        elif task.name in ("barycenter", "rigid_formation"):
            assert task is not by_name[task.name]
        p = points + 0.01
        assert np.array_equal(task.sigma(p), new.sigma(p))
        assert np.array_equal(task.jacobian(p), new.jacobian(p))
        for a, b in zip(task.desired(0.0), new.desired(0.0), strict=True):
            assert np.array_equal(np.asarray(a), np.asarray(b))
    # the formation follows the reference: robot 0's destination is it, not its slot
    form = next(task for task in after if task.name == "rigid_formation")
    bary = next(task for task in after if task.name == "barycenter")
    dest = np.asarray(bary.desired(0.0).sigma_d)[:2] + form.offsets[0]
    assert np.allclose(dest, ctrl.references[0])


def test_an_event_after_new_references_remakes_every_task_and_moves_the_slots() -> None:
    from nsbcontrol.mission.schema import EventSpec

    ctrl, points = _walled_controller()
    ctrl.stack()
    slots = ctrl.slot_points(0.0)
    n = ctrl.n
    ctrl.guide_step(0.0, points, np.zeros((0, n)), np.zeros((0, n, 2)), True)
    assert ctrl.references
    ctrl.apply(EventSpec.model_validate({"at": 1.0, "gain": {"task": "obstacle_avoidance", "gain": 0.3}}))
    task = next(task for task in ctrl.stack() if task.name == "obstacle_avoidance")
    assert task.lambda_o == 0.3
    ctrl.apply(EventSpec.model_validate({"at": 2.0, "barycenter": {"target": [0.5, 1.8]}}))
    moved = ctrl.slot_points(2.0)
    assert np.allclose(moved - slots, np.asarray([0.5, 1.8]) - np.asarray(ctrl.mission.tasks[1].spec.target))


def _boulder_guide(**kwargs: Any) -> Any:
    """A guide round a disc of radius 0.4 m at (0.8, 1.75), no walls; the paper's line formation
    (5 robots 0.3 m apart: radius 0.6 m) with its centre at (0.8, 3.4)."""
    from nsbcontrol.control.guidance.geodesic import Guide
    from nsbcontrol.formations import line
    from nsbcontrol.obstacles import Circle

    offsets = line(5, 0.3, np.deg2rad(-25.0))
    guide = Guide((Circle((0.8, 1.75), 0.4),), 0.16, extent=np.array([[0.2, 0.2], [1.4, 0.7], [0.8, 3.4]]),
                  **kwargs)
    return guide, offsets, np.array([0.8, 3.4]) + offsets


def test_the_team_is_led_whole_round_a_disc_with_room_for_its_formation_on_one_side() -> None:
    guide, offsets, slots = _boulder_guide()
    R = float(np.hypot(*offsets.T).max())
    assert pytest.approx(0.6) == R
    centre = np.array([0.8, 0.5])
    shift = guide.update_lead(True, centre + offsets, slots)
    assert shift is not None and guide.leading == (0.8, 3.4)
    # the barycenter follows its references (each the target moved by the shift) to the target
    walk = [centre]
    for _ in range(200):
        shift = guide.update_lead(False, walk[-1] + offsets, slots)
        if shift is None:
            break
        walk.append(np.array([0.8, 3.4]) + shift)
    pts = np.array(walk)
    # every point of the way keeps the formation's radius + d + margin from the disc's rim
    rim = np.hypot(pts[1:, 0] - 0.8, pts[1:, 1] - 1.75) - 0.4
    assert rim.min() >= R + 0.16 + 0.02 - 1e-9
    # on one side of the disc, not through it, and let go once the straight way has room: beyond
    # the disc, where the line from there to the target keeps R + d
    beside = np.abs(pts[:, 1] - 1.75) < 0.4 + R + 0.16
    assert beside.any() and len(set(np.sign(pts[beside, 0] - 0.8))) == 1
    last = pts[-1]
    assert shift is None and guide.leading is None
    far = np.linspace(last, [0.8, 3.4], 200)
    assert (np.hypot(far[:, 0] - 0.8, far[:, 1] - 1.75) - 0.4).min() >= R + 0.16 - 1e-9
    before = pts[-2]
    near = np.linspace(before, [0.8, 3.4], 200)
    assert (np.hypot(near[:, 0] - 0.8, near[:, 1] - 1.75) - 0.4).min() < R + 0.16 + 0.02


def test_the_team_is_not_led_where_its_straight_way_or_its_target_has_no_need_or_no_room() -> None:
    guide, offsets, slots = _boulder_guide()
    # the disc well to the side of the straight way: the formation passes whole as it is
    assert guide.update_lead(True, np.array([2.6, 0.5]) + offsets, slots + [1.8, 0.0]) is None
    # a target within R + d of the disc (the paper's, 0.5 m past its segment): no room there
    assert guide.update_lead(True, np.array([0.8, 0.5]) + offsets, slots - [0.0, 1.0]) is None
    # only the robots' own ways (guidance: robots)
    alone, _, _ = _boulder_guide(lead=False)
    assert alone.update_lead(True, np.array([0.8, 0.5]) + offsets, slots) is None
    # nor when the only way is more than lead_ratio times the straight one
    short, _, _ = _boulder_guide(lead_ratio=1.0)
    assert short.update_lead(True, np.array([0.8, 0.5]) + offsets, slots) is None

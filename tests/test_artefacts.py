"""Run artefacts: the log's one column schema both ways, the typed summary and its file, the metrics
helpers and the safety monitor against hand-made geometry, and a result in a notebook."""

from __future__ import annotations

import itertools
import json
import re
from pathlib import Path
from typing import Any

import numpy as np
import pytest

from nsbcontrol.errors import NSBError
from nsbcontrol.mission import example_text, loads_mission
from nsbcontrol.obstacles import Circle, Obstacle, ObstacleField, Polygon, Segment
from nsbcontrol.run.folder import RunData, write_run
from nsbcontrol.run.log import COLUMNS, Log
from nsbcontrol.run.metrics import DENSE_PAIRS_MAX, FloatArray, SafetyMonitor
from nsbcontrol.run.summary import SUMMARY_SCHEMA_VERSION, RunSummary, reached_at, stall_episodes
from nsbcontrol.sim import simulate


@pytest.fixture(scope="module")
def short_run():  # type: ignore[no-untyped-def]
    text = example_text("paper").replace("duration: 100.0", "duration: 12.0").replace("at: 50.0", "at: 6.0")
    return simulate(loads_mission(text))


def test_active_records_read_as_the_per_step_lists_they_hold() -> None:
    """The columns of the active obstacle records against their per-(step, robot) lists: the
    summary's avoidance times summed record by record, the figure's flags, a slice of steps."""
    text = example_text("circle_100").replace("duration: 60.0", "duration: 8.0")
    run = simulate(loads_mission(text), engine="loop")
    log, T = run.log, run.mission.timing.control_period
    by_hand: dict[tuple[int, str, int], float] = {}
    for row in log.active:
        for robot, items in enumerate(row):
            for a in items:
                key = (robot, a.source, a.index)
                by_hand[key] = by_hand.get(key, 0.0) + T
    assert len(by_hand) > 20
    assert {(a.robot, a.source, a.index): a.time for a in run.summary.avoidance} == \
        {k: round(v, 6) for k, v in by_hand.items()}
    flags = np.array([[any(a.source == "robot" for a in items) for items in row] for row in log.active])
    assert np.array_equal(log.active.any_of("robot"), flags) and flags.any()
    assert not log.active.any_of("obstacle").any()           # circle_100 has no obstacles
    part = log.rows(10, 20).active
    assert len(part) == 10 and [part[k] for k in range(10)] == [log.active[j] for j in range(10, 20)]


def test_log_table_round_trips_through_one_schema(short_run) -> None:  # type: ignore[no-untyped-def]
    table = short_run.log.table()
    present = [c.name for c in COLUMNS if c.name in table.column_names]
    assert table.column_names[:len(present)] == present
    assert set(present) == {c.name for c in COLUMNS} - {"estimate_error"}   # a centralized run's
    back = Log.from_table(table, short_run.mission.robots.count)
    assert back.table().equals(table)
    np.testing.assert_array_equal(back.pose, short_run.log.pose)
    assert back.active == short_run.log.active and any(a for row in back.active for a in row)
    # the safe law puts its barrier on the bodies above the mission's tasks
    assert set(back.levels) == {"body_barrier", "obstacle_avoidance", "barycenter", "rigid_formation"}
    assert back.levels["body_barrier"].set_based
    assert back.levels["obstacle_avoidance"].set_based and back.levels["rigid_formation"].per_robot
    # a step's rows: the generic per-task error is the norm of the composition's error vector
    lv = back.levels["rigid_formation"]
    np.testing.assert_allclose(lv.error, np.sqrt(np.nansum(lv.robot_error ** 2, axis=1)), rtol=1e-12)


@pytest.mark.parametrize("dtype", [np.float64, np.int32, np.int64, np.int8, np.bool_])
def test_arrow_arrays_from_buffers_equal_pyarrows_own(dtype: type) -> None:
    """The log's columns made from their buffers equal ``pa.array`` of the same values: with and
    without nulls, of lengths that do not fill the last byte of a bitmap, from a strided view."""
    import pyarrow as pa

    from nsbcontrol.run.log import arrow_array, arrow_strings

    rng = np.random.default_rng(5)
    for n in (0, 1, 7, 8, 9, 1001):
        raw = rng.normal(size=2 * n) * 50
        values = (raw > 0 if dtype is np.bool_ else raw.astype(dtype))[::2]     # not contiguous
        nulls = rng.random(n) < 0.3
        if dtype is np.float64:
            values[nulls] = np.nan
        for mask in (None, nulls):
            ours, theirs = arrow_array(values, mask), pa.array(values, mask=mask)
            assert ours.type == theirs.type and ours.null_count == theirs.null_count
            assert ours.is_null().equals(theirs.is_null())
            # the values, nulls filled alike (NaN equal to NaN, which Array.equals does not take)
            fill = False if dtype is np.bool_ else 0
            np.testing.assert_array_equal(ours.fill_null(fill).to_numpy(zero_copy_only=False),
                                          theirs.fill_null(fill).to_numpy(zero_copy_only=False))
    words = ["obstacle", "robot", "", "σ̃ λ"]
    assert arrow_strings(words).equals(pa.array(words, pa.string()))


def test_a_run_folder_is_read_back_and_drawn_without_pandas(short_run, tmp_path: Path) -> None:  # type: ignore[no-untyped-def]
    """``nsb report`` and the figure helper read log.parquet and draw from it; pyarrow imports
    pandas (a quarter of a second) for many of its numpy conversions, so a fresh process that
    loads a run folder, draws a figure and writes log.mcap must not have pandas loaded, while
    its log is the one written."""
    import subprocess
    import sys

    pytest.importorskip("pandas")       # otherwise there is nothing it could import
    folder = write_run(short_run, tmp_path / "run")
    probe = ("import sys, io, numpy as np\n"
             "from nsbcontrol.run.folder import RunData\n"
             "from nsbcontrol.viz.figures import fig_activity\n"
             "from nsbcontrol.export.mcap import write_mcap\n"
             f"run = RunData.load({str(folder)!r})\n"
             "fig_activity(run).savefig(io.BytesIO(), format='png')\n"
             "write_mcap(run)\n"
             "print('pandas' in sys.modules, sum(len(a) for row in run.log.active for a in row))\n")
    out = subprocess.run([sys.executable, "-c", probe], capture_output=True, text=True, timeout=300)
    assert out.returncode == 0, out.stderr
    records = sum(len(a) for row in short_run.log.active for a in row)
    assert records > 0 and out.stdout.split() == ["False", str(records)]


def test_summary_file_round_trip_and_version(short_run, tmp_path: Path) -> None:  # type: ignore[no-untyped-def]
    s = short_run.summary
    path = tmp_path / "summary.json"
    s.save(path)
    again = RunSummary.load(path)
    assert again == s and again.schema_version == SUMMARY_SCHEMA_VERSION
    data = json.loads(path.read_text())
    data["schema_version"] = 1
    with pytest.raises(NSBError, match="schema_version 1"):
        RunSummary.from_dict(data)
    del data["schema_version"], data["contacts"]
    with pytest.raises(NSBError, match="contacts"):
        RunSummary.from_dict(data)


@pytest.mark.parametrize("damage", ["empty", "truncated", "other_schema", "other_team"])
def test_a_damaged_or_foreign_log_is_named_in_one_line(short_run, tmp_path: Path, damage: str,  # type: ignore[no-untyped-def]
                                                       capsys: pytest.CaptureFixture[str]) -> None:
    import pyarrow.parquet as pq

    from .test_missions import nsb_here

    folder = write_run(short_run, tmp_path / "run")
    log = folder / "log.parquet"
    table = pq.read_table(log)
    if damage == "empty":
        log.write_bytes(b"")
    elif damage == "truncated":
        log.write_bytes(log.read_bytes()[: log.stat().st_size // 2])
    elif damage == "other_schema":
        meta = {**table.schema.metadata, b"nsbcontrol.log_schema": b"1"}
        pq.write_table(table.replace_schema_metadata(meta), log)
    else:
        pq.write_table(table.slice(0, table.num_rows - 1), log)       # a row short of 5 robots a step
    expected = {"empty": "damaged, not a Parquet log (empty)",
                "truncated": "damaged, not a Parquet log (cut short or overwritten)",
                "other_schema": "log schema version '1'; this nsbcontrol reads version",
                "other_team": "not the log of 5 robots"}[damage]
    with pytest.raises(NSBError, match=re.escape(expected)):
        RunData.load(folder)
    for command in (["report", str(folder)], ["compare", str(folder), str(folder)]):
        code, _, err = nsb_here(capsys, *command)
        lines = [ln for ln in err.splitlines() if ln.strip()]
        assert code == 2 and len(lines) == 1 and expected in lines[0] and str(log) in lines[0], err


def test_summary_as_plain_data_is_dataclasses_asdict() -> None:
    """to_dict takes the avoidance records without asdict: the same data, in the same order."""
    from dataclasses import asdict

    from nsbcontrol.files import json_safe

    run = simulate(loads_mission(example_text("circle_100").replace("duration: 60.0", "duration: 6.0")))
    s = run.summary
    assert len(s.avoidance) > 64
    assert json.dumps(s.to_dict()) == json.dumps(json_safe(asdict(s)))


def test_json_text_writes_long_lists_a_record_a_line() -> None:
    """Indented JSON whose long lists of records (dicts, or lists) take a line each: the same data
    as json's own indented text, NaN and inf as null; a list that is not made of records, or whose
    records cannot be told apart from their text, indented as json does."""
    from nsbcontrol.files import RECORDS_PER_LINE, json_safe, json_text

    n = RECORDS_PER_LINE + 1
    data: dict[str, Any] = {
        "flat": [{"i": k, "x": float("nan") if k == 3 else k / 7, "s": "a"} for k in range(n)],
        "rows": [(k, None, float("inf")) for k in range(n)],
        "empty": [{} for _ in range(n)],
        "tricky": [{"s": "}, {" if k == 5 else "b"} for k in range(n)],       # the separator in a string
        "nested": [{"k": k, "in": [{"a": 1}, {"b": 2}]} for k in range(n)],
        "mixed": [[1], {"a": 1}] * n,
        "short": [{"k": 1}] * RECORDS_PER_LINE,
        "deeper": {"list": [[k, k + 1] for k in range(n)]},
    }
    text = json_text(data)
    assert json.loads(text) == json.loads(json.dumps(json_safe(data), indent=2))
    lines = text.splitlines()

    def one_line(key: str) -> bool:       # the key's records each on a line, after its own
        at = next(k for k, line in enumerate(lines) if line.lstrip().startswith(f'"{key}": ['))
        pad = len(lines[at]) - len(lines[at].lstrip())
        body = lines[at + 1:at + 1 + n]
        try:
            records = [json.loads(line.rstrip(",")) for line in body]
        except json.JSONDecodeError:
            return False
        return all(len(line) - len(line.lstrip()) == pad + 2 for line in body) and \
            lines[at + 1 + n].strip().startswith("]") and len(records) == n

    assert one_line("flat") and one_line("rows") and one_line("empty") and one_line("list")
    assert not any(one_line(key) for key in ("tricky", "nested", "mixed"))
    assert lines[lines.index('  "short": [') + 1] == "    {"          # short: as json indents it


def test_reached_at_and_stall_episodes_closed_cases() -> None:
    t = np.arange(10) * 0.5
    assert reached_at(t, np.array([0, 0, 1, 0, 1, 1, 1, 1, 1, 1], bool)) == 2.0   # held from t[4]
    assert reached_at(t, np.ones(10, bool)) == 0.0
    assert reached_at(t, np.r_[np.ones(9), 0].astype(bool)) is None             # not held to the end
    assert reached_at(t[:0], np.zeros(0, bool)) is None
    slow = np.zeros((10, 2), bool)
    slow[1:6, 0] = True          # 5 steps = 2.5 s
    slow[7:9, 1] = True          # 1 s
    eps = stall_episodes(t, slow, 2.0)
    assert [(e.robot, e.start, e.duration) for e in eps] == [(0, 0.5, 2.5)]
    assert stall_episodes(t, slow, 0.5)[1].duration == 1.0
    edge = np.zeros((10, 3), bool)
    edge[0:2, 2] = edge[8:10, 2] = True     # from the first step, and to the last
    edge[3:6, 0] = True
    assert [(e.robot, e.start, e.duration) for e in stall_episodes(t, edge, 0.9)] == \
        [(0, 1.5, 1.5), (2, 0.0, 1.0), (2, 4.0, 1.0)]


def test_safety_monitor_contacts_and_intrusions_against_geometry() -> None:
    """Two robots approaching head-on and a third driving up to a segment, at known speeds: episode
    counts, depths and first times follow from the geometry."""
    seg = Segment((0.0, 1.0), (1.0, 1.0))
    mon = SafetyMonitor([seg], n=3, body_radius=0.04, safety_distance=0.16, intrusion_tolerance=0.01,
                        avoid_robots=True)
    dt = 0.01
    t = np.arange(1, 101) * dt
    xy = np.zeros((100, 3, 2))
    xy[:, 0, 0] = 0.2 + 0.5 * t            # robot 0 → +x
    xy[:, 1, 0] = 0.8 - 0.5 * t            # robot 1 → −x: centre distance 0.6 − t
    xy[:, :2, 1] = 0.3
    xy[:, 2] = np.stack([np.full(100, 0.5), 0.7 + 0.3 * t], axis=1)    # robot 2 → the segment at y = 1
    mon.observe(0.0, dt, xy[:50])          # in two blocks: an episode spans them
    mon.observe(0.5, dt, xy[50:])
    r = mon.report()
    dist = np.hypot(*(xy[:, 0] - xy[:, 1]).T)
    assert r["min_robot_distance"]["value"] == pytest.approx(dist.min())
    contact = dist < 0.08
    assert r["contacts"]["robot_robot"]["count"] == 1
    assert r["contacts"]["robot_robot"]["first"][0]["t"] == pytest.approx(t[np.argmax(contact)])
    assert r["contacts"]["robot_robot"]["total_time"] == pytest.approx(contact.sum() * dt)
    assert r["contacts"]["robot_robot"]["deepest"] == pytest.approx((0.08 - dist).max())
    intr = dist < 0.15
    assert r["intrusions"]["robot_robot"]["total_time"] == pytest.approx(intr.sum() * dt)
    gap = 1.0 - xy[:, 2, 1]                  # robot 2's centre to the segment
    assert r["min_obstacle_clearance"]["value"] == pytest.approx(gap.min() - 0.04)
    assert r["contacts"]["robot_obstacle"]["count"] == 1 and (gap < 0.04).any()
    assert r["intrusions"]["robot_obstacle"]["total_time"] == pytest.approx((gap < 0.15).sum() * dt)


def _assert_episodes(got: dict[str, Any], label: str, dist: FloatArray, keys: list[list[int]], dt: float,
                     below: float, edge: float, more_than: int) -> None:
    """A monitor's episodes (count, time, depth, first starts) of the keys whose values ``dist``
    (S, K) hold below ``below``, as deep as ``edge − dist``, counted from the whole run at once."""
    hold = dist < below
    starts = hold & ~np.vstack([np.zeros((1, len(keys)), bool), hold[:-1]])
    assert got["count"] == starts.sum() > more_than, label
    assert got["total_time"] == pytest.approx(hold.sum() * dt)
    assert got["deepest"] == pytest.approx((edge - dist)[hold].max())
    first = sorted((round((t + 1) * dt, 6), keys[p]) for t, p in np.argwhere(starts))
    assert sorted((f["t"], f[label]) for f in got["first"]) == first[:20], label


def test_a_small_teams_monitor_against_numpy_over_blocks() -> None:
    """Five robots jostling (every pair watched, only those that come close measured): the closest
    pair and time, and the contact and intrusion episodes of every pair, counted over three blocks
    from numpy's (S, P) distances of the whole run."""
    rng = np.random.default_rng(12)
    n, S, dt = 5, 60, 0.01
    xy = np.cumsum(rng.normal(0.0, 0.02, (S, n, 2)), axis=0) + rng.uniform(0, 0.3, (1, n, 2))
    mon = SafetyMonitor([], n, 0.04, 0.16, 0.01, True)
    assert mon._pairs is not None
    for start in (0, 25, 40):
        stop = {0: 25, 25: 40, 40: S}[start]
        mon.observe(start * dt, dt, xy[start:stop])
    r = mon.report()
    pairs = np.stack(np.triu_indices(n, 1), axis=1)
    gap = xy[:, pairs[:, 0]] - xy[:, pairs[:, 1]]
    dist = np.hypot(gap[..., 0], gap[..., 1])                                  # (S, P)
    s, k = np.unravel_index(int(np.argmin(dist)), dist.shape)
    assert r["min_robot_distance"]["value"] == pytest.approx(dist.min(), rel=1e-15)
    assert r["min_robot_distance"]["robots"] == [int(x) for x in pairs[k]]
    assert r["min_robot_distance"]["t"] == pytest.approx((s + 1) * dt)
    # an intrusion holds within d − tolerance and is as deep as it is within d
    for kind, below, edge in (("contacts", 0.08, 0.08), ("intrusions", 0.15, 0.16)):
        _assert_episodes(r[kind]["robot_robot"], "robots", dist, [[int(x) for x in q] for q in pairs], dt,
                         below, edge, 0)


def _walk_past_obstacles(seed: int, n: int, S: int) -> tuple[FloatArray, list[Obstacle]]:
    """``n`` robots random-walking for ``S`` samples among a circle, a segment and a triangle."""
    rng = np.random.default_rng(seed)
    obstacles: list[Obstacle] = [Circle((0.3, 0.3), 0.08), Segment((0.0, 0.7), (0.6, 0.7)),
                                 Polygon([(0.7, 0.1), (0.95, 0.15), (0.8, 0.4)])]
    xy = np.cumsum(rng.normal(0.0, 0.006, (S, n, 2)), axis=0) + rng.uniform(0.05, 0.9, (1, n, 2))
    return xy, obstacles


def test_a_small_teams_obstacle_monitor_against_numpy_over_blocks() -> None:
    """Robots random-walking among three obstacles, fed in three blocks that cut the kernel's
    windows of samples: the closest (robot, obstacle) sample and every pair's contact and intrusion
    episodes, counted from the obstacles' own numpy distances at every sample."""
    from nsbcontrol.run.metrics import OBSTACLE_WINDOW

    n, S, dt, r, d, tol = 6, 7 * OBSTACLE_WINDOW + 5, 0.01, 0.04, 0.16, 0.01
    xy, obstacles = _walk_past_obstacles(3, n, S)
    mon = SafetyMonitor(obstacles, n, r, d, tol, True)
    cuts = (0, OBSTACLE_WINDOW + 7, 4 * OBSTACLE_WINDOW - 3, S)
    for a, b in itertools.pairwise(cuts):
        mon.observe(a * dt, dt, xy[a:b])
    got = mon.report()
    dist = np.stack([ob.distance(xy.reshape(-1, 2)).distance.reshape(S, n) for ob in obstacles],
                    axis=2).reshape(S, -1)                                     # (S, robot-major keys)
    keys = [[i, k] for i in range(n) for k in range(len(obstacles))]
    s, k = np.unravel_index(int(np.argmin(dist)), dist.shape)
    closest = got["min_obstacle_clearance"]
    assert closest["value"] == pytest.approx(dist[s, k] - r, rel=1e-12, abs=1e-15)
    assert [closest["robot"], closest["obstacle"]] == keys[k]
    assert closest["t"] == pytest.approx((s + 1) * dt)
    for kind, below, edge in (("contacts", r, r), ("intrusions", d - tol, d)):
        _assert_episodes(got[kind]["robot_obstacle"], "robot_obstacle", dist, keys, dt, below, edge, 1)


def test_the_obstacle_block_kernel_measures_every_sample_that_can_matter() -> None:
    """The kernel's watched keys hold every key that comes within ``watch`` at some sample (with a
    window of one sample, no other); their distances are exact wherever they are within it (exact
    or +inf beyond); its closest sample is numpy's argmin, with a window of one sample and of many."""
    from nsbcontrol import _kernels

    xy, obstacles = _walk_past_obstacles(5, 9, 300)
    field = ObstacleField(obstacles)
    pk = field.packed
    assert pk is not None
    robots = np.array([0, 2, 3, 5, 8], dtype=np.intp)
    m = len(obstacles)
    dist = field.distances(xy[:, robots].reshape(-1, 2)).reshape(300, -1)      # robot-major keys
    for watch in (0.05, 0.12):
        within = (dist < watch).any(axis=0)
        assert within.any() and not within.all()
        for stride in (1, 32):
            closest, s, k, keys, out = _kernels.obstacle_block(xy, robots, pk.shapes, pk.params,
                                                               pk.edges, watch, stride)
            assert (s, k) == np.unravel_index(int(np.argmin(dist)), dist.shape)
            assert closest == dist[s, k]
            cols = [int(np.flatnonzero(robots == i)[0]) * m + k for i, k in keys]
            assert cols == sorted(cols)                           # robot-major, as every key is
            assert set(np.flatnonzero(within)) <= set(cols)
            if stride == 1:                 # no bound then: only the 1e-9 margin, which none is within
                assert set(np.flatnonzero(within)) == set(cols)
            ref = dist[:, cols]
            assert np.array_equal(out[ref < watch], ref[ref < watch])
            assert np.all((out == ref) | (np.isinf(out) & (ref >= watch)))


@pytest.mark.parametrize("stride", [1, 5, 40])
def test_the_monitors_pair_kernel_against_numpy(stride: int) -> None:
    """The monitor's compiled pair pass: the closest sample and pair (numpy's argmin of the (S, P)
    distances); the pairs it watches, each pair's distances where its window's bound falls below
    the watched distance and +inf elsewhere (every sample that is within it measured, none whose
    window's first distance less both robots' travel in it stays beyond); a block's travel."""
    from nsbcontrol import _kernels

    rng = np.random.default_rng(8)
    S, n, watch = 12, 40, 0.1
    xy = np.cumsum(rng.normal(0, 0.01, (S, n, 2)), axis=0) + rng.uniform(0, 1.0, (1, n, 2))
    pairs = np.stack(np.triu_indices(n, 1), axis=1).astype(np.intp)
    gap = xy[:, pairs[:, 0]] - xy[:, pairs[:, 1]]
    dist = np.hypot(gap[..., 0], gap[..., 1])                                  # (S, P)
    assert _kernels.block_travel(xy) == np.sqrt(((xy - xy[:1]) ** 2).sum(axis=2).max())
    low = np.empty_like(dist)           # each sample's window's bound, from numpy
    for a in range(0, S, stride):
        w = xy[a:a + stride]
        reach = np.sqrt(((w - w[:1]) ** 2).sum(axis=2).max(axis=0))             # (n,)
        low[a:a + stride] = dist[a] - reach[pairs[:, 0]] - reach[pairs[:, 1]]
    assert np.all(dist >= low - 1e-12)                        # the bound the pass relies on
    at, k, keys, out = _kernels.pair_block(xy, pairs, watch, stride)
    assert (at, k) == np.unravel_index(int(np.argmin(dist)), dist.shape)
    watched = (low < watch).any(axis=0)                # random distances: none within the margin
    assert 0 < watched.sum() < len(pairs) and np.array_equal(keys, pairs[watched])
    assert ((dist < watch).any(axis=0) <= watched).all()
    ref = dist[:, watched]
    np.testing.assert_allclose(out[low[:, watched] < watch], ref[low[:, watched] < watch],
                               rtol=1e-15, atol=0.0)
    assert np.all(np.isinf(out[low[:, watched] >= watch]))
    if stride == 1:                     # no bound then, every watched sample is within
        assert np.array_equal(np.isfinite(out), ref < watch + 1e-9)
    # the closest sample is found wherever it falls; a tie goes to the first in (s, k) order
    tied = np.zeros((3, 3, 2))          # pair (1, 2) at sample 1 as close as pair (0, 1) at 2
    tied[:, 1, 0], tied[:, 2, 0] = [0.5, 0.5, 0.25], [1.0, 0.75, 1.0]
    three = np.array([[0, 1], [0, 2], [1, 2]], dtype=np.intp)
    assert _kernels.pair_block(tied, three, 0.1, stride)[:2] == (1, 2)
    edge = np.zeros((2, 2, 2))
    edge[:, 1, 0] = watch           # a pair exactly at the distance: not closer, but kept for the exact test
    assert len(_kernels.pair_block(edge, pairs[:1], watch, stride)[2]) == 1
    none = _kernels.pair_block(xy, pairs[:0], watch, stride)
    assert none[:2] == (-1, -1) and none[2].shape == (0, 2) and none[3].shape == (S, 0)


@pytest.mark.parametrize("spread", [1.2, 400.0])
def test_safety_monitor_large_team_path_equals_dense(spread: float) -> None:
    """The large-team path (pairs from a cell grid once per block) reports what the all-pairs path
    does, with episodes running on across blocks; far apart, its closest pair still exact."""
    rng = np.random.default_rng(4)
    n = DENSE_PAIRS_MAX + 6
    xy = rng.uniform(0, spread, (30, n, 2)) + np.linspace(0, 0.05, 30)[:, None, None]
    dense = SafetyMonitor([], n, 0.04, 0.16, 0.01, True)
    dense._pairs = np.stack(np.triu_indices(n, 1), axis=1)      # force the all-pairs path
    large = SafetyMonitor([], n, 0.04, 0.16, 0.01, True)
    assert large._pairs is None
    for start in (0, 10, 20):       # three blocks of 10 physics steps
        dense.observe(start * 0.01, 0.01, xy[start:start + 10])
        large.observe(start * 0.01, 0.01, xy[start:start + 10])
    a, b = dense.report(), large.report()
    assert a["min_robot_distance"] == b["min_robot_distance"]
    for kind in ("contacts", "intrusions"):
        for key in ("count", "total_time", "deepest"):
            assert a[kind]["robot_robot"][key] == pytest.approx(b[kind]["robot_robot"][key]), (kind, key)
        assert a[kind]["robot_robot"]["first"] == b[kind]["robot_robot"]["first"]
    assert (a["contacts"]["robot_robot"]["count"] > 0) == (spread < 10)


def test_safety_monitor_large_team_obstacle_pairs_equal_all_pairs() -> None:
    """A large team watches only the robots that can reach an obstacle (or be the closest to one)
    in a block; it reports what watching every (robot, obstacle) pair reports."""
    rng = np.random.default_rng(6)
    n = DENSE_PAIRS_MAX + 30
    obstacles = [Circle((0.5, 0.5), 0.1), Segment((1.5, 0.0), (1.5, 1.0))]
    xy = rng.uniform(0, 2.0, (30, n, 2)) + np.linspace(0, 0.08, 30)[:, None, None]
    every = SafetyMonitor(obstacles, n, 0.04, 0.16, 0.01, True)
    every.all_obstacle_pairs = True
    near = SafetyMonitor(obstacles, n, 0.04, 0.16, 0.01, True)
    assert not near.all_obstacle_pairs
    for start in (0, 10, 20):
        every.observe(start * 0.01, 0.01, xy[start:start + 10])
        near.observe(start * 0.01, 0.01, xy[start:start + 10])
    a, b = every.report(), near.report()
    assert a["min_obstacle_clearance"] == b["min_obstacle_clearance"]
    for kind in ("contacts", "intrusions"):
        assert a[kind]["robot_obstacle"] == b[kind]["robot_obstacle"], kind
    assert a["contacts"]["robot_obstacle"]["count"] > 0 and a["intrusions"]["robot_obstacle"]["count"] > 0
    far = SafetyMonitor(obstacles, n, 0.04, 0.16, 0.01, True)      # nobody near: the closest still exact
    far_every = SafetyMonitor(obstacles, n, 0.04, 0.16, 0.01, True)
    far_every.all_obstacle_pairs = True
    away = xy[:10] + 50.0
    far.observe(0.0, 0.01, away)
    far_every.observe(0.0, 0.01, away)
    assert far.report()["min_obstacle_clearance"] == far_every.report()["min_obstacle_clearance"]


def test_missions_summaries_and_studies_read_well_in_a_notebook() -> None:
    """A mission, a summary and a study each print on one line and show as an HTML table that
    holds what the CLI prints (tasks in priority order, the verdict, each variant's rate)."""
    from nsbcontrol import load_mission, study

    m = load_mission("paper").with_changes({"duration": 2.0, "events": []})
    assert "\n" not in repr(m) and repr(m).startswith("Mission('paper': 5 khepera2 robots")
    page = m._repr_html_()
    assert "obstacle_avoidance, barycenter, rigid_formation" in page and "law safe" in page
    result = study(m, [0, 1, 2], ["controller.law=safe,paper"], workers=0, report=False)
    head, rows = result.rows()
    assert [r[0] for r in rows] == ["law=safe", "law=paper"] and head[1] == "success (95 % interval)"
    for st, row in zip(result.stats, rows, strict=True):
        assert row[1].startswith(f"{st['successes']}/3 = ")
    page = result._repr_html_()
    assert all(r[1] in page for r in rows) and "\n" not in repr(result)
    from nsbcontrol import simulate

    summary = simulate(m).summary
    assert repr(summary) == f"RunSummary('paper', seed 7: {summary.verdict()[1]})"


def test_result_in_a_notebook(short_run, tmp_path: Path) -> None:  # type: ignore[no-untyped-def]
    html = short_run._repr_html_()
    _, verdict = short_run.summary.verdict()
    assert verdict in html and html.count("data:image/png;base64,") == 3
    df = short_run.to_pandas()
    assert len(df) == len(short_run.log.t) * 5 and "robot_error.rigid_formation" in df.columns
    folder = write_run(short_run, tmp_path / "run")
    run = RunData.load(folder)          # the files give back what the result holds
    assert run.summary == short_run.summary
    np.testing.assert_array_equal(run.formation_error, short_run.log.levels["rigid_formation"].true_robot_error)

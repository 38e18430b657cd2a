"""Figures, report page, animation and comparison, all drawn from a run folder's files (headless)."""

from __future__ import annotations

import re
import shutil
from pathlib import Path
from typing import Any

import numpy as np
import pytest
from PIL import Image

from nsbcontrol.mission import example_text, loads_mission
from nsbcontrol.run.folder import write_run
from nsbcontrol.sim import simulate
from nsbcontrol.viz import FIGURES, RunData, build_report, render
from nsbcontrol.viz.animate import animate
from nsbcontrol.viz.compare import compare

PANELS = {"fig4_snapshots": 5, "fig5_paths": 1, "fig6_formation_errors": 1, "fig7_barycenter": 1,
          "distances": 2, "obstacle_activity": 1, "commands": 2,
          "task_errors": 4}   # the body barrier of the safe law, then the paper's three tasks


@pytest.fixture(scope="module")
def run_dir(tmp_path_factory: pytest.TempPathFactory) -> Path:
    text = example_text("paper").replace("duration: 100.0", "duration: 14.0").replace("at: 50.0", "at: 8.0")
    result = simulate(loads_mission(text))
    out = tmp_path_factory.mktemp("run") / "paper"
    write_run(result, out)
    render(out, report=False, mcap=False, csv=True)
    return out


def test_every_figure_from_the_log(run_dir: Path) -> None:
    run = RunData.load(run_dir)
    assert set(PANELS) == set(FIGURES)
    for stem, make in FIGURES.items():
        fig = make(run)
        assert len([ax for ax in fig.axes if ax.get_label() != "<colorbar>"]) == PANELS[stem], stem
        for ax in fig.axes:
            assert ax.get_xlabel() or ax.get_ylabel(), f"{stem}: every panel is labelled"
        units = [ax.get_xlabel() for ax in fig.axes] + [ax.get_ylabel() for ax in fig.axes]
        assert any(u.endswith(("(s)", "(m)")) for u in units), f"{stem}: axes in m and s"
    for f in run_dir.glob("*.svg"):
        f.unlink()
    written = render(run_dir)
    assert not any(p.suffix == ".svg" for p in written) and not list(run_dir.glob("*.svg")), \
        "vector copies only when asked for"
    written = render(run_dir, svg=True)
    for stem in FIGURES:
        png, svg = run_dir / f"{stem}.png", run_dir / f"{stem}.svg"
        assert png in written and svg in written
        with Image.open(png) as im:
            w, h = im.size
            assert w >= 600 and h >= 300, (stem, im.size)
            assert im.info.get("dpi", (150, 150))[0] == pytest.approx(150, abs=1)
        assert svg.read_text().lstrip().startswith("<?xml")


def test_snapshot_figure_shows_the_true_robot_size(run_dir: Path) -> None:
    run = RunData.load(run_dir)
    fig = FIGURES["fig4_snapshots"](run)
    radii = sorted({round(p.get_radius(), 6) for p in fig.axes[0].patches if hasattr(p, "get_radius")})
    assert run.model.body_radius in radii and run.safety_distance / 2 in radii


def test_barycenter_figure_matches_the_log(run_dir: Path) -> None:
    run = RunData.load(run_dir)
    fig = FIGURES["fig7_barycenter"](run)
    lines = fig.axes[0].get_lines()
    dashed = [ln for ln in lines if ln.get_linestyle() == "--"]
    np.testing.assert_allclose(dashed[0].get_ydata(), 0.80)
    np.testing.assert_allclose(dashed[1].get_ydata(), 1.50)
    solid_x = next(ln for ln in lines if ln.get_linestyle() == "-")
    pts = run.model.control_points(run.pose[-1])
    assert solid_x.get_ydata()[-1] == pytest.approx(pts[:, 0].mean())


def test_report_page(run_dir: Path) -> None:
    render(run_dir)
    page = (run_dir / "report.html").read_text()
    assert page.startswith("<!DOCTYPE html>")
    assert page.count("data:image/png;base64,") == len(FIGURES)      # self-contained
    assert not re.search(r'src="(?!data:)', page)                   # nothing loaded from elsewhere
    assert 'id="verdict"' in page and "Verdict:" in page
    for key in ("min robot–robot centre distance", "contacts", "safety-area intrusions", "stalls"):
        assert key in page
    assert "obstacle_avoidance &gt; barycenter &gt; rigid_formation" in page


def test_nsb_report_reproduces_the_same_files(run_dir: Path, tmp_path: Path) -> None:
    render(run_dir, svg=True)
    copy = tmp_path / "copy"
    shutil.copytree(run_dir, copy)
    for f in [*copy.glob("*.png"), *copy.glob("*.svg")]:
        f.unlink()
    render(copy, svg=True)
    for stem in FIGURES:
        for ext in ("png", "svg"):
            assert (copy / f"{stem}.{ext}").read_bytes() == (run_dir / f"{stem}.{ext}").read_bytes(), stem
    assert build_report(RunData.load(copy)) == (run_dir / "report.html").read_text()


def test_a_run_drawn_from_memory_is_the_run_read_back_from_its_folder(tmp_path: Path) -> None:
    """`nsb run` draws the result it holds; `nsb report` reads the folder: the same files, byte
    for byte (figures, report.html, log.mcap and its layout)."""
    text = example_text("paper").replace("duration: 100.0", "duration: 10.0").replace("at: 50.0", "at: 5.0")
    result = simulate(loads_mission(text))
    memory, disk = tmp_path / "memory", tmp_path / "disk"
    for folder in (memory, disk):
        write_run(result, folder)
    render(memory, run=RunData.from_result(result, memory))
    render(disk)
    names = sorted(p.name for p in disk.iterdir())
    assert names == sorted(p.name for p in memory.iterdir()) and "log.mcap" in names and "report.html" in names
    for name in names:
        assert (memory / name).read_bytes() == (disk / name).read_bytes(), name


def _drawing_here(run: RunData, out: Path, here: list[str]):  # type: ignore[no-untyped-def]
    from nsbcontrol.viz.figures import save_figure

    def draw(stem: str) -> list[Path]:
        here.append(stem)
        return save_figure(FIGURES[stem](run), out, stem, ("png",))

    return draw


def test_a_helper_process_draws_figures_byte_for_byte_as_this_one(run_dir: Path, tmp_path: Path) -> None:
    from nsbcontrol.viz.helper import FigureHelper

    render(run_dir)
    run = RunData.load(run_dir)
    here: list[str] = []
    with FigureHelper() as helper:
        done = helper.share(list(FIGURES), _drawing_here(run, tmp_path, here), run_dir, tmp_path, ("png",))
    # the helper claims a figure from the end of the list the moment the sharing starts, so it
    # draws at least one whatever its start-up takes; this process draws the others from the start
    assert set(done) == set(FIGURES) and 0 < len(here) < len(FIGURES)
    assert here == list(FIGURES)[:len(here)]
    for stem in FIGURES:
        assert done[stem] == [tmp_path / f"{stem}.png"]
        assert (tmp_path / f"{stem}.png").read_bytes() == (run_dir / f"{stem}.png").read_bytes(), stem


def test_figures_a_helper_cannot_draw_are_drawn_here(run_dir: Path, tmp_path: Path) -> None:
    from nsbcontrol.viz.helper import FigureHelper

    render(run_dir)
    run = RunData.load(run_dir)
    here: list[str] = []
    nothing = tmp_path / "not-a-run"
    nothing.mkdir()
    out = tmp_path / "out"
    out.mkdir()
    with FigureHelper() as helper:      # it reads the run from a folder that holds none
        done = helper.share(list(FIGURES), _drawing_here(run, out, here), nothing, out, ("png",))
    assert sorted(here) == sorted(FIGURES), "every figure drawn here, the helper's one too"
    for stem in FIGURES:
        assert (out / f"{stem}.png").read_bytes() == (run_dir / f"{stem}.png").read_bytes(), stem
    assert not list(nothing.iterdir()) and set(done) == set(FIGURES)


def test_csv_has_the_parquet_columns(run_dir: Path) -> None:
    import pyarrow.csv as pacsv
    import pyarrow.parquet as pq

    table = pq.read_table(run_dir / "log.parquet")
    csv = pacsv.read_csv(run_dir / "log.csv")
    assert csv.column_names == table.column_names
    assert csv.num_rows == table.num_rows
    np.testing.assert_allclose(csv.column("x").to_numpy(), table.column("x").to_numpy())


def test_animation_gif(run_dir: Path) -> None:
    path = animate(RunData.load(run_dir), run_dir / "anim.gif", fps=5, speed=7.0)
    with Image.open(path) as im:
        assert im.format == "GIF"
        assert im.n_frames == len(np.arange(0.0, 13.8 + 1e-9, 7.0 / 5))


def test_compare_runs(run_dir: Path, tmp_path: Path) -> None:
    other = tmp_path / "other"
    text = example_text("paper").replace("duration: 100.0", "duration: 14.0").replace("at: 50.0", "at: 8.0")
    write_run(simulate(loads_mission(text).model_copy(update={"seed": 8})), other)
    rows, files = compare([run_dir, other], tmp_path / "cmp")
    assert [r["seed"] for r in rows] == [7, 8]
    assert all(f.is_file() for f in files)


def test_mcap_round_trip_with_an_independent_reader(run_dir: Path) -> None:
    """log.mcap read back with mcap's container reader and rosbags' own CDR decoder (ROS 2 Humble
    type definitions, not ours) equals the log."""
    from mcap.reader import make_reader
    from rosbags.typesys import Stores, get_typestore

    from nsbcontrol.export.mcap import write_mcap

    run = RunData.load(run_dir)
    path = write_mcap(run)
    store = get_typestore(Stores.ROS2_HUMBLE)
    poses: dict[int, list[tuple[float, float, float, float]]] = {i: [] for i in range(run.n)}
    cmds: dict[int, list[tuple[float, float]]] = {i: [] for i in range(run.n)}
    scenes = targets = errors = 0
    lines: list[tuple[int, str]] = []
    steps = {round(float(t) * 1e9): j for j, t in enumerate(run.t)}
    with path.open("rb") as f:
        reader = make_reader(f)
        assert reader.get_header().profile == "ros2"
        for schema, channel, message in reader.iter_messages(log_time_order=True):
            msg = store.deserialize_cdr(message.data, schema.name)
            topic = channel.topic
            if topic.endswith("/pose"):
                i = int(topic.split("/")[1].removeprefix("robot")) - 1      # /robot1 is index 0
                assert schema.name == "geometry_msgs/msg/PoseStamped" and msg.header.frame_id == "world"
                assert msg.header.stamp.sec * 10**9 + msg.header.stamp.nanosec == message.log_time
                q = msg.pose.orientation
                poses[i].append((message.log_time / 1e9, msg.pose.position.x, msg.pose.position.y,
                                 2 * np.arctan2(q.z, q.w)))
            elif topic.endswith("/cmd_vel"):
                i = int(topic.split("/")[1].removeprefix("robot")) - 1      # /robot1 is index 0
                assert schema.name == "geometry_msgs/msg/Twist"
                cmds[i].append((msg.linear.x, msg.angular.z))
            elif topic.startswith("/scene"):
                assert schema.name == "visualization_msgs/msg/MarkerArray"
                j = steps[message.log_time]
                if topic == "/scene/robots":        # each robot's body and its ring of diameter d
                    rings = [m for m in msg.markers if m.ns == "safety_rings"]
                    assert [m.id for m in rings] == list(range(run.n))
                    for m in rings:
                        assert m.scale.x == m.scale.y == run.safety_distance and m.color.a < 1
                        assert (m.pose.position.x, m.pose.position.y) == tuple(run.pose[j, m.id, :2])
                    scenes += 1
                elif topic == "/scene/targets":     # the barycenter target and the slots about it
                    target = next(m for m in msg.markers if m.ns == "target")
                    assert (target.pose.position.x, target.pose.position.y) == tuple(run.barycenter_target[j])
                    slots = next(m for m in msg.markers if m.ns == "slots")
                    got = np.array([(q.x, q.y) for q in slots.points])
                    assert got.shape == (run.n, 2)
                    np.testing.assert_allclose(got.mean(axis=0), run.barycenter_target[j], atol=1e-12)
                    targets += 1
            elif topic.startswith("/task_errors/"):
                lv = run.log.levels[topic.removeprefix("/task_errors/")]
                assert schema.name == "std_msgs/msg/Float64"        # on the true poses, where they apply
                np.testing.assert_equal(msg.data, (lv.error if lv.set_based else lv.true_error)[steps[message.log_time]])
                errors += 1
            elif topic == "/rosout":
                assert schema.name == "rcl_interfaces/msg/Log"
                lines.append((message.log_time, msg.msg))
    assert scenes == targets == len(run.t) and errors == len(run.t) * len(run.log.levels)
    # each phase's start at its time, the verdict last
    assert lines[0] == (round(run.summary.phases[1].start * 1e9), lines[0][1])
    assert lines[0][1].startswith(f"phase 1 starts at {run.summary.phases[1].start:g} s")
    assert lines[-1][1] == f"verdict: {run.summary.verdict()[1]}"
    for i in range(run.n):
        got = np.array(poses[i])
        np.testing.assert_allclose(got[:, 0], run.t, atol=1e-9)
        np.testing.assert_allclose(got[:, 1:3], run.pose[:, i, :2], atol=1e-12)
        np.testing.assert_allclose(np.angle(np.exp(1j * (got[:, 3] - run.pose[:, i, 2]))), 0.0, atol=1e-12)
        np.testing.assert_allclose(np.array(cmds[i]), np.column_stack([run.v[:, i], run.omega[:, i]]), atol=1e-12)


def test_animation_mp4(run_dir: Path) -> None:
    import imageio_ffmpeg

    path = animate(RunData.load(run_dir), run_dir / "anim.mp4", fps=5, speed=7.0)
    head = path.read_bytes()[:12]
    assert head[4:8] == b"ftyp"                                   # an ISO media file
    frames, _ = imageio_ffmpeg.count_frames_and_secs(str(path))   # ffmpeg decodes it
    assert frames == len(np.arange(0.0, 13.8 + 1e-9, 7.0 / 5))


def test_figures_number_robots_from_one_label_events_and_keep_norms_positive(run_dir: Path) -> None:
    """What a person reads in the figures: robots 1…n in every legend and label (as Fig. 4 and
    the paper), the event named on every time plot, no negative tick on an axis of norms."""
    from nsbcontrol.viz.figures import fig_commands, fig_distances, fig_paths, fig_snapshots, fig_task_errors

    run = RunData.load(run_dir)
    names = [f"robot {i + 1}" for i in range(run.n)]
    for make in (fig_paths, fig_commands):
        ax = make(run).axes[0]
        assert [t.get_text() for t in ax.get_legend().get_texts()] == names, make.__name__
    labels = [t.get_text() for ax in fig_snapshots(run).axes for t in ax.texts]
    assert sorted(set(labels)) == sorted(str(i + 1) for i in range(run.n))
    event = run.summary.phases[1].event
    assert event and any(t.get_text() == event for t in fig_distances(run).axes[0].texts)
    for ax in fig_task_errors(run).axes:
        assert ax.get_ylim()[0] >= 0 and all(tick >= 0 for tick in ax.get_yticks() if ax.get_ylim()[0] <= tick)
    from nsbcontrol.run.summary import summary_sections

    safety = dict(summary_sections(run.summary, run.mission)["safety"])
    a, b = run.summary.min_robot_distance.robots       # the data: 0-based
    assert f"(robots {a + 1} and {b + 1}, t = " in safety["min robot–robot centre distance"]


def test_report_captions_say_what_each_figure_shows_and_stalls_are_not_green(run_dir: Path,
                                                                             tmp_path: Path) -> None:
    import html

    from nsbcontrol.viz.figures import caption, verdict_color, write_figures

    folder = tmp_path / "run"
    shutil.copytree(run_dir, folder)
    run = RunData.load(folder)
    write_figures(run)
    captions = re.findall(r"<figcaption>(.*?)</figcaption>", build_report(run))
    assert captions == [html.escape(f"{caption(stem)} ({stem}.png)") for stem in FIGURES]
    assert captions[1].startswith("Fig. 5: paths")
    page = build_report(run)
    green, amber, red = verdict_color(True, 0), verdict_color(True, 2), verdict_color(False, 0)
    assert len({green, amber, red}) == 3
    ok, _ = run.summary.verdict()
    assert verdict_color(ok, run.summary.stalls.count) in page


def _drawn(fig: object) -> list[tuple[str, list[np.ndarray]]]:
    """What a figure shows, panel by panel: its labels and the data of its lines."""
    return [(ax.get_xlabel() + "|" + ax.get_ylabel(), [np.asarray(ln.get_xydata()) for ln in ax.get_lines()])
            for ax in fig.axes]  # type: ignore[attr-defined]


def test_a_result_draws_its_figures_without_a_folder(run_dir: Path) -> None:
    """result.figure / result.figures: the figures `nsb run` writes, from memory, the same lines
    as those drawn from the run's folder; names as stems or the part that names one alone."""
    from nsbcontrol.errors import ArgumentError
    from nsbcontrol.mission import load_mission

    result = simulate(load_mission(run_dir / "mission.yaml"))
    from_disk = RunData.load(run_dir)
    figures = result.figures()
    assert list(figures) == list(FIGURES)
    for stem, fig in figures.items():
        theirs = _drawn(FIGURES[stem](from_disk))
        mine = _drawn(fig)
        assert [label for label, _ in mine] == [label for label, _ in theirs], stem
        for (_, a), (_, b) in zip(mine, theirs, strict=True):
            assert len(a) == len(b) and all(np.allclose(x, y, equal_nan=True) for x, y in zip(a, b, strict=True)), stem
    for name, stem in [("fig5", "fig5_paths"), ("paths", "fig5_paths"), ("fig5_paths", "fig5_paths"),
                       ("activity", "obstacle_activity"), ("task_errors", "task_errors")]:
        assert _drawn(result.figure(name))[0][0] == _drawn(figures[stem])[0][0], name
    for bad in ("errors", "fig9", "", "fig"):
        with pytest.raises(ArgumentError, match="figure: expected one of fig4_snapshots"):
            result.figure(bad)


#: A robot's name in text a person reads: "robot 3", "robots 2 and 4", "robots 1, 3 and 5", "/robot2/".
_NAMED = re.compile(r"\brobots? (\d+(?:(?:, | and )\d+)*)\b|/robot(\d+)/")


def _numbers(text: str) -> set[int]:
    found: set[int] = set()
    for listed, topic in _NAMED.findall(text):
        found |= {int(x) for x in re.findall(r"\d+", listed or topic)}
    return found


def test_every_output_a_person_reads_numbers_the_robots_from_1(run_dir: Path, tmp_path: Path,
                                                                capsys: pytest.CaptureFixture[str]) -> None:
    """The figures' text, the console's tables, report.html and log.mcap's topics of one run all
    name the paper's robots 1…n, never 0 (the data keep 0-based indices)."""
    from matplotlib.text import Text
    from mcap.reader import make_reader

    from .test_missions import nsb_here

    folder = tmp_path / "run"
    shutil.copytree(run_dir, folder)
    code, out, err = nsb_here(capsys, "report", str(folder))
    assert code == 0, err
    run = RunData.load(folder)
    everyone = set(range(1, run.n + 1))
    figures = {stem: " ".join(t.get_text() for t in make(run).findobj(Text)) for stem, make in FIGURES.items()}
    with (folder / "log.mcap").open("rb") as f:
        topics = " ".join(f"{c.topic}/" for c in make_reader(f).get_summary().channels.values())  # type: ignore[union-attr]
    page = re.sub(r"<[^>]+>|data:image/png;base64,[^\"]+", " ", (folder / "report.html").read_text())
    outputs = {**{f"figure {stem}": text for stem, text in figures.items()}, "console": out,
               "report.html": page, "log.mcap topics": topics}
    for where, text in outputs.items():
        assert _numbers(text) <= everyone, f"{where} names robots {sorted(_numbers(text) - everyone)}"
    # the outputs that name every robot name each of them
    for where in ("figure fig5_paths", "figure fig6_formation_errors", "figure commands",
                  "figure obstacle_activity", "log.mcap topics"):
        assert _numbers(outputs[where]) == everyone, where
    assert _numbers(out) and _numbers(page), "the tables name the robots closest to each other"


def test_mcap_messages_are_the_bytes_mcap_ros2_encodes_for_each(run_dir: Path, tmp_path: Path) -> None:
    """log.mcap fills stand-in fields of messages encoded once; every message it holds is the one
    mcap_ros2 encodes from that message's own fields, byte for byte."""
    import io

    from mcap.reader import make_reader
    from mcap_ros2.writer import Writer

    from nsbcontrol.export import ros_msgs as rm
    from nsbcontrol.export.mcap import RING, write_mcap

    run = RunData.load(run_dir)
    buf = io.BytesIO()
    ref = Writer(buf)
    schemas = {name: ref.register_msgdef(name, text) for name, text in (rm.POSE_STAMPED, rm.TWIST, rm.MARKER_ARRAY)}
    r, d = max(run.model.body_radius, 0.01), run.safety_distance
    assert d is not None
    for j, t in enumerate(run.t):
        ns = round(float(t) * 1e9)
        scene = []
        for i in range(run.n):
            x, y, th = run.pose[j, i]
            ref.write_message(f"/robot{i + 1}/pose", schemas[rm.POSE_STAMPED[0]], rm.pose_stamped(t, x, y, th), ns, ns)
            mx, my, mth = run.measured[j, i]
            ref.write_message(f"/robot{i + 1}/pose_measured", schemas[rm.POSE_STAMPED[0]],
                              rm.pose_stamped(t, mx, my, mth), ns, ns)
            ref.write_message(f"/robot{i + 1}/cmd_vel", schemas[rm.TWIST[0]], rm.twist(run.v[j, i], run.omega[j, i]),
                              ns, ns)
            scene.append(rm.marker(t, "robots", i, rm.CYLINDER, center=(x, y), scale=(2 * r, 2 * r, 0.03),
                                   color=(0.9, 0.4, 0.1, 1.0)))
            scene.append(rm.marker(t, "safety_rings", i, rm.CYLINDER, center=(x, y), scale=(d, d, 0.002), color=RING))
        ref.write_message("/scene/robots", schemas[rm.MARKER_ARRAY[0]], {"markers": scene}, ns, ns)
    ref.finish()

    def messages(f: object, topics: set[str] | None = None) -> dict[tuple[str, int], bytes]:
        return {(c.topic, m.log_time): bytes(m.data) for _, c, m in make_reader(f).iter_messages()  # type: ignore[arg-type]
                if c.topic != "/scene/obstacles" and (topics is None or c.topic in topics)}

    buf.seek(0)
    expected = messages(buf)
    with write_mcap(run, tmp_path / "log.mcap").open("rb") as f:
        got = messages(f, {topic for topic, _ in expected})
    assert len(got) == len(expected) == len(run.t) * (3 * run.n + 1)
    assert got == expected


def test_a_large_team_is_drawn_and_logged_as_a_whole(tmp_path: Path) -> None:
    """From LARGE_TEAM robots on: no label, legend line or topic per robot; Fig. 5 says how many
    paths it draws; Fig. 6 shows the team's spread (its largest error is the log's); log.mcap
    holds the team as SPHERE_LIST markers whose points are the robots' positions."""
    from matplotlib.collections import EllipseCollection
    from mcap.reader import make_reader
    from rosbags.typesys import Stores, get_typestore

    from nsbcontrol.export.mcap import write_mcap
    from nsbcontrol.mission import load_example
    from nsbcontrol.run.folder import LARGE_TEAM

    mission = load_example("circle_100").with_changes({"duration": 4.0})
    assert mission.robots.count >= LARGE_TEAM
    folder = write_run(simulate(mission), tmp_path / "team")
    run = RunData.load(folder)
    snapshots = FIGURES["fig4_snapshots"](run)
    assert not snapshots.axes[0].texts and any(isinstance(c, EllipseCollection) for c in snapshots.axes[0].collections)
    errors = FIGURES["fig6_formation_errors"](run)
    largest = next(ln for ln in errors.axes[0].get_lines() if ln.get_label() == "largest")
    np.testing.assert_allclose(largest.get_ydata(), np.nanmax(run.formation_error, axis=1))
    assert len(errors.axes[0].get_lines()) < 10
    store = get_typestore(Stores.ROS2_HUMBLE)
    steps = 0
    with write_mcap(run).open("rb") as f:
        reader = make_reader(f)
        topics = {c.topic for c in reader.get_summary().channels.values()}  # type: ignore[union-attr]
        errors = {f"/task_errors/{name}" for name in run.log.levels}
        assert topics == {"/scene/obstacles", "/scene/robots", "/scene/targets", "/rosout"} | errors
        for schema, _, message in reader.iter_messages(topics=["/scene/robots"]):
            msg = store.deserialize_cdr(message.data, schema.name)
            bodies = next(m for m in msg.markers if m.ns == "robots")
            assert bodies.type == 7 and len(bodies.points) == run.n
            xy = np.array([(p.x, p.y) for p in bodies.points])
            assert np.array_equal(xy, run.pose[steps, :, :2])
            steps += 1
    assert steps == len(run.t)


def _layout_faults(fig: Any) -> list[str]:
    """What of a drawn figure's text is cut off or overlaps: every panel's ink (its ticks' and
    axis labels, title and legends included) inside the canvas, no two panels' ink overlapping,
    the figure's title clear of every panel."""
    from matplotlib.transforms import Bbox

    fig.canvas.draw()
    renderer = fig.canvas.get_renderer()
    canvas = Bbox.from_bounds(0, 0, fig.bbox.width, fig.bbox.height).expanded(1.0, 1.0)
    inks = [(k, ax.get_tightbbox(renderer)) for k, ax in enumerate(fig.axes) if ax.get_visible()]
    faults = [f"panel {k} reaches out of the canvas: {ink.bounds} in {canvas.bounds}"
              for k, ink in inks if not canvas.containsx(ink.x0 + 1) or not canvas.containsx(ink.x1 - 1)
              or not canvas.containsy(ink.y0 + 1) or not canvas.containsy(ink.y1 - 1)]
    shrunk = [(k, ink.padded(-1.0)) for k, ink in inks]      # a pixel of antialiasing may touch
    faults += [f"panels {a} and {b} overlap" for i, (a, p) in enumerate(shrunk) for b, q in shrunk[i + 1:]
               if p.overlaps(q)]
    title = fig._suptitle
    if title is not None and title.get_text():
        box = title.get_window_extent(renderer).padded(-1.0)
        faults += [f"the title overlaps panel {k}" for k, ink in shrunk if box.overlaps(ink)]
        if not canvas.containsy(box.y1):
            faults.append("the title reaches out of the canvas")
    return faults


@pytest.mark.parametrize("mission", ["paper", "polygon_field", "decentralized_paper", "circle_100"])
def test_every_figure_keeps_its_text_on_the_canvas_and_apart(mission: str, run_dir: Path,
                                                             tmp_path: Path) -> None:
    """Every figure of a run, for a few teams (5 robots, 12 with their legends, a decentralized
    one with its observer panel, a large one drawn as a whole): no label cut off by the canvas's
    edge, none drawn over another panel's."""
    from nsbcontrol.mission import load_example

    if mission == "paper":
        folder = run_dir
    else:
        m = load_example(mission)
        short = {"duration": 6.0} | {f"events.{k}.at": 3.0 for k, e in enumerate(m.events) if e.at is not None}
        folder = write_run(simulate(m.with_changes(short)), tmp_path / mission)
    run = RunData.load(folder)
    faults = {stem: found for stem, make in FIGURES.items() if (found := _layout_faults(make(run)))}
    assert not faults, faults

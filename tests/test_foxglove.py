"""Foxglove live: a WebSocket viewer of `nsb run --foxglove` and of a live run gets the run's topics."""

from __future__ import annotations

import json
import os
import struct
import subprocess
import sys
import threading
from pathlib import Path
from typing import Any

import numpy as np
import pytest

pytest.importorskip("foxglove")
websockets = pytest.importorskip("websockets.sync.client")

from nsbcontrol.export.foxglove import BACKLOG, Stream, address  # noqa: E402
from nsbcontrol.export.scene import Scene  # noqa: E402
from nsbcontrol.run.folder import RunData  # noqa: E402

SUBPROTOCOL = "foxglove.sdk.v1"


class Viewer:
    """A Foxglove WebSocket client: the server's advertised channels, subscribed by topic; each
    message decoded with rosbags' own ROS 2 types (not ours)."""

    def __init__(self, url: str) -> None:
        from rosbags.typesys import Stores, get_typestore

        self._connection = websockets.connect(url, subprotocols=[SUBPROTOCOL], open_timeout=30)
        self.ws = self._connection.__enter__()
        self.store = get_typestore(Stores.ROS2_HUMBLE)
        self.channels: dict[str, dict[str, Any]] = {}
        while "/rosout" not in self.channels:
            msg = self.ws.recv(timeout=30)
            if isinstance(msg, str) and json.loads(msg)["op"] == "advertise":
                self.channels.update({c["topic"]: c for c in json.loads(msg)["channels"]})
        self._subs: dict[int, dict[str, Any]] = {}

    def subscribe(self, topics: list[str]) -> None:
        subs = [{"id": k, "channelId": self.channels[t]["id"]} for k, t in enumerate(topics)]
        self._subs = {k: self.channels[t] for k, t in enumerate(topics)}
        self.ws.send(json.dumps({"op": "subscribe", "subscriptions": subs}))

    def messages(self, until: str) -> list[tuple[str, int, Any]]:
        """(topic, log time ns, message) until a /rosout line containing ``until`` arrives."""
        out = []
        while True:
            msg = self.ws.recv(timeout=60)
            if isinstance(msg, str):
                continue
            op, sub, t_ns = struct.unpack_from("<BIQ", msg)
            assert op == 1                          # message data
            c = self._subs[sub]
            decoded = self.store.deserialize_cdr(bytes(msg[13:]), c["schemaName"])
            out.append((c["topic"], t_ns, decoded))
            if c["topic"] == "/rosout" and until in decoded.msg:
                return out

    def close(self) -> None:
        self._connection.__exit__(None, None, None)


def test_foxglove_addresses_are_host_and_port() -> None:
    assert address("8765") == ("127.0.0.1", 8765)
    assert address("0.0.0.0:0") == ("0.0.0.0", 0)
    from nsbcontrol.errors import ArgumentError

    for bad in ("", "host:", "70000", "x:-1", "127.0.0.1:port"):
        with pytest.raises(ArgumentError, match="PORT"):
            address(bad)


def test_a_viewer_of_nsb_run_foxglove_gets_the_runs_scene_errors_and_verdict(tmp_path: Path) -> None:
    """`nsb run paper --foxglove 127.0.0.1:0` says where it serves, streams once a viewer
    subscribes, and what the viewer decodes is the run's log: the robots' bodies where the log has
    them, each task error as logged, the event and the verdict; the channels are log.mcap's, topic
    for topic and schema for schema."""
    from mcap.reader import make_reader

    out = tmp_path / "run"
    with subprocess.Popen([sys.executable, "-m", "nsbcontrol", "run", "paper", "--out", str(out), "--quiet",
                           "--no-report", "--foxglove", "127.0.0.1:0", "--speed", "10"],
                          stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True,
                          env={**os.environ, "MPLBACKEND": "Agg", "COLUMNS": "200"}) as proc:
        try:
            assert proc.stdout is not None
            url = None
            for line in proc.stdout:
                if line.startswith("foxglove: open "):
                    url = line.split()[2]
                    break
            assert url is not None and url.startswith("ws://127.0.0.1:"), proc.stderr.read() if proc.stderr else ""
            viewer = Viewer(url)
            topics = ["/scene/robots", "/task_errors/rigid_formation", "/task_errors/barycenter", "/rosout"]
            viewer.subscribe(topics)
            got = viewer.messages(until="verdict")
            viewer.close()
            assert proc.wait(timeout=120) == 0, proc.stderr.read() if proc.stderr else ""
        finally:
            if proc.poll() is None:      # it waits for a viewer: never leave it behind
                proc.kill()

    run = RunData.load(out)
    steps = {round(float(t) * 1e9): j for j, t in enumerate(run.t)}
    seen = {t: 0 for t in topics}
    for topic, t_ns, msg in got:
        seen[topic] += 1
        if topic == "/rosout":
            continue
        j = steps[t_ns]
        if topic == "/scene/robots":
            bodies = sorted((m.id, m.pose.position.x, m.pose.position.y) for m in msg.markers if m.ns == "robots")
            assert np.array_equal(np.array([b[1:] for b in bodies]), run.pose[j, :, :2])
        else:
            lv = run.log.levels[topic.rsplit("/", 1)[1]]
            assert not lv.set_based and msg.data == lv.true_error[j]
    # a viewer that keeps up gets most steps (a busy machine may make it drop some); what it got
    # was the log's
    assert min(seen[t] for t in topics[:3]) > 0.5 * len(run.t)
    lines = [msg.msg for topic, _, msg in got if topic == "/rosout"]
    assert lines[-1] == f"verdict: {run.summary.verdict()[1]}"
    assert any(line.startswith("phase 1 starts at 50 s") for line in lines)
    # the same topics and schemas as the run's log.mcap
    from nsbcontrol.viz.render import render

    render(out, report=False, mcap=True)
    with (out / "log.mcap").open("rb") as f:
        summary = make_reader(f).get_summary()
    assert summary is not None
    recorded = {c.topic: (summary.schemas[c.schema_id].name, summary.schemas[c.schema_id].data.decode())
                for c in summary.channels.values()}
    streamed = {t: (c["schemaName"], c["schema"]) for t, c in viewer.channels.items()}
    assert streamed == recorded
    assert {c["encoding"] for c in viewer.channels.values()} == {"cdr"}
    assert json.loads((out / "foxglove_layout.json").read_text())["content"]["type"] == "split"


def test_a_viewer_that_stops_reading_never_holds_the_publisher_up() -> None:
    """A viewer subscribed to everything that reads nothing: publishing goes on (the server holds
    BACKLOG messages for it and drops the oldest), far past what its socket and backlog hold."""
    from nsbcontrol.mission import load_example

    scene = Scene.of_mission(load_example("paper"))
    with Stream(scene, port=0) as stream:
        viewer = Viewer(stream.url)
        viewer.subscribe(list(viewer.channels))
        assert stream.wait_for_viewer()
        payload = bytes(4096)
        done = threading.Event()

        def publish() -> None:
            for k in range(40 * BACKLOG):       # 80 MB for a viewer that reads none of it
                stream.publish("/scene/robots", payload, k)
            done.set()

        threading.Thread(target=publish, daemon=True).start()
        assert done.wait(timeout=120)
        viewer.close()


def test_a_closing_server_serves_its_viewers_to_the_last_message_then_stops_when_they_leave() -> None:
    """What was published before close() reaches a viewer still reading (the SDK sends in the
    background), and close() returns once the viewer has gone."""
    from nsbcontrol.export.foxglove import LINGER
    from nsbcontrol.mission import load_example

    scene = Scene.of_mission(load_example("paper"))
    stream = Stream(scene, port=0)
    viewer = Viewer(stream.url)
    viewer.subscribe(["/rosout"])
    assert stream.wait_for_viewer()
    count = BACKLOG // 2                 # within the backlog: none may be dropped
    for k in range(count):
        stream.line(0.2 * k, f"line {k}", 2)
    closed = threading.Event()
    threading.Thread(target=lambda: (stream.close(), closed.set()), daemon=True).start()
    got = viewer.messages(until=f"line {count - 1}")
    assert [m.msg for _, _, m in got] == [f"line {k}" for k in range(count)]
    viewer.close()
    assert closed.wait(timeout=LINGER + 30)     # and it stopped once the viewer had gone


def test_a_live_run_streams_each_step_to_a_viewer_as_it_is_taken(tmp_path: Path) -> None:
    """`nsb live --foxglove`'s runner: a viewer of a live run against the emulators gets each
    control step's measured poses, as the run's log has them, and the verdict at the end; another
    viewer, subscribed to every topic, reads nothing, and the loop keeps every deadline."""
    from nsbcontrol.live import LiveRunner

    from .test_live import Rig

    rig = Rig()
    try:
        with Stream(Scene.of_mission(rig.mission), port=0) as stream:
            stalled = Viewer(stream.url)
            stalled.subscribe(list(stalled.channels))
            viewer = Viewer(stream.url)
            viewer.subscribe(["/robot1/pose_measured", "/rosout"])
            assert stream.wait_for_viewer()
            summary: dict[str, Any] = {}
            thread = threading.Thread(target=lambda: summary.update(s=LiveRunner(
                rig.mission, rig.io(), rig.config(), tmp_path / "live", stream=stream).run(duration=3.0)))
            thread.start()
            got = viewer.messages(until="verdict")
            thread.join(timeout=60)
            viewer.close()
            stalled.close()
    finally:
        rig.close()
    s = summary["s"]
    assert s.halted is None and s.loop is not None and s.loop.steps == 15
    assert s.loop.missed_deadlines == 0
    run = RunData.load(tmp_path / "live")
    poses = [(t_ns, m.pose.position.x, m.pose.position.y) for topic, t_ns, m in got if topic != "/rosout"]
    assert len(poses) == 15
    for t_ns, x, y in poses:
        j = int(np.argmin(np.abs(run.t * 1e9 - t_ns)))
        assert round(float(run.t[j]) * 1e9) == t_ns
        assert (x, y) == tuple(run.measured[j, 0, :2])
    assert got[-1][2].msg == f"verdict: {s.verdict()[1]}"


def test_the_layout_is_what_foxglove_s_own_layout_builder_writes_and_the_shipped_one_is_current() -> None:
    """foxglove_layout.json equals the layout built with the SDK's foxglove.layouts from the same
    panels; docs/foxglove_layout.json is the paper's (`python -m nsbcontrol.export.layout`)."""
    import foxglove.layouts as fl

    from nsbcontrol.export.layout import layout, layout_json
    from nsbcontrol.mission import load_example

    scene = Scene.of_mission(load_example("paper"))
    three_d = fl.ThreeDeePanel(title="scene (world frame, from above)", config=fl.ThreeDeeConfig(
        camera_state=fl.ThreeDeeCameraState(perspective=False, phi=0.0, distance=4.0), follow_tf="world",
        topics={t: fl.BaseRendererRosMarkerTopicSettings(visible=True)
                for t in ("/scene/obstacles", "/scene/robots", "/scene/targets")}))
    errors = fl.PlotPanel(title="task errors (m)", config=fl.PlotConfig(
        paths=[fl.PlotSeries(label=name, value=f"/task_errors/{name}.data") for name in scene.tasks],
        show_legend=True))
    speeds = fl.PlotPanel(title="forward speed v (m/s)", config=fl.PlotConfig(
        paths=[fl.PlotSeries(label=f"robot {i + 1}", value=f"/robot{i + 1}/cmd_vel.linear.x") for i in range(5)],
        show_legend=True))
    log = fl.LogPanel(title="phases and verdict", config=fl.LogConfig(topic_to_render="/rosout"))
    built = fl.Layout(content=fl.SplitContainer(direction="row", items=[
        fl.SplitItem(proportion=2.0, content=three_d),
        fl.SplitItem(proportion=1.0, content=fl.SplitContainer(direction="column", items=[
            fl.SplitItem(proportion=1.0, content=errors), fl.SplitItem(proportion=1.0, content=speeds),
            fl.SplitItem(proportion=0.6, content=log)]))]))
    assert layout(scene) == json.loads(built.to_json())
    shipped = Path(__file__).resolve().parents[1] / "docs" / "foxglove_layout.json"
    assert shipped.read_text() == layout_json(scene)


def test_nsb_live_foxglove_says_where_it_serves_and_streams_the_run(tmp_path: Path) -> None:
    """`nsb live paper --foxglove 127.0.0.1:0` against the emulators prints the stream's address;
    a viewer there gets the robots' measured poses and the verdict, and the run ends cleanly."""
    import yaml

    from .test_live import Rig, _free_udp_port

    rig = Rig(port=_free_udp_port())
    robots = tmp_path / "robots.yaml"
    robots.write_text(yaml.safe_dump(rig.config().model_dump()))
    try:
        with subprocess.Popen([sys.executable, "-m", "nsbcontrol", "live", "paper", "--robots", str(robots),
                               "--out", str(tmp_path / "run"), "--duration", "3", "--foxglove", "127.0.0.1:0"],
                              stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True,
                              env={**os.environ, "MPLBACKEND": "Agg", "COLUMNS": "200"}) as proc:
            try:
                assert proc.stdout is not None
                url = next((line.split()[3] for line in proc.stdout if line.startswith("foxglove: live on ")),
                           None)
                assert url is not None and url.startswith("ws://127.0.0.1:")
                viewer = Viewer(url)
                viewer.subscribe(["/robot3/pose", "/rosout"])
                got = viewer.messages(until="verdict")
                viewer.close()
                _, err = proc.communicate(timeout=120)
            finally:
                if proc.poll() is None:
                    proc.kill()
    finally:
        rig.close()
    assert proc.returncode == 0, err
    assert "Traceback" not in err
    run = RunData.load(tmp_path / "run")
    poses = [(t_ns, m.pose.position.x, m.pose.position.y) for topic, t_ns, m in got if topic == "/robot3/pose"]
    assert poses
    for t_ns, x, y in poses:      # a live run's pose is the measured one
        j = int(np.argmin(np.abs(run.t * 1e9 - t_ns)))
        assert (x, y) == tuple(run.measured[j, 2, :2])
    assert got[-1][2].msg == f"verdict: {run.summary.verdict()[1]}"

"""Real-robot I/O against emulators over real pseudo-terminals and UDP on loopback: the SerCom
protocol, malformed datagrams, the watchdog, signals, and a live run against the simulation."""

from __future__ import annotations

import importlib.util
import os
import re
import signal
import socket
import struct
import subprocess
import sys
import tempfile
import threading
import time
from pathlib import Path

import numpy as np
import pyarrow.parquet as pq
import pytest
import yaml

from nsbcontrol.errors import RobotIOError
from nsbcontrol.io.emulator import KheperaEmulator
from nsbcontrol.io.khepera2 import Khepera2
from nsbcontrol.io.serial_robots import SerialRobots
from nsbcontrol.io.udp import POSES_PER_DATAGRAM, PoseStreamer, UdpPoseSource, datagrams, decode, encode
from nsbcontrol.live import LiveRunner, RobotsFile
from nsbcontrol.mission import load_example
from nsbcontrol.robotio import FakeClock, PoseSample, RobotIO
from nsbcontrol.robots import Command
from nsbcontrol.run.summary import RunSummary
from nsbcontrol.sim import simulate
from nsbcontrol.sim.result import start_poses

from .cases import wait_until


@pytest.fixture
def emu():  # type: ignore[no-untyped-def]
    e = KheperaEmulator((0.1, 0.2, 0.3))
    yield e
    e.close()


def test_every_command_and_its_reply(emu: KheperaEmulator) -> None:
    k = Khepera2(emu.port, robot=3)
    assert k.version() == ("5.02", "5.01")                        # K-Team's documented reply
    k.set_speed(10, -5)
    assert emu.units == (10, -5)
    assert wait_until(lambda: k.read_speed() == (10, -5))        # measured speeds: after the lag
    k.stop()
    assert emu.units == (0, 0)
    assert wait_until(lambda: k.read_speed() == (0, 0))
    k.set_position(1000, -1000)
    # the wheels' lag tail below half a unit (4 mm/s, τ = 30 ms) turns them ≤ 0.12 mm: ≤ 2 pulses
    np.testing.assert_allclose(k.read_position(), (1000, -1000), atol=2)
    emu.proximity = [1, 2, 3, 4, 5, 6, 7, 1023]
    assert k.proximity() == [1, 2, 3, 4, 5, 6, 7, 1023]
    k.led(0, 1)
    k.led(1, 2)
    assert emu.leds == [1, 1]
    assert emu.received[:3] == ["B", "D,10,-5", "E"]            # the wire format
    assert k.stats.retries == 0 and k.stats.garbled == 0


def test_position_counters_follow_the_wheels(emu: KheperaEmulator) -> None:
    """0.08 mm per pulse: a wheel at u units covers u·8 mm/s, i.e. 100·u pulses per second."""
    k = Khepera2(emu.port)
    k.set_position(0, 0)
    x0 = emu.pose[0]
    k.set_speed(5, 5)
    assert wait_until(lambda: emu.pose[0] - x0 > 0.02)
    k.stop()
    # the wheels' lag lets the robot coast after the stop: compare once it stands still (on a busy
    # machine the pose is read long enough after the counters for the coasting to show)
    last = [emu.pose]

    def standing() -> bool:
        now = emu.pose
        still = bool(np.hypot(*(now[:2] - last[0][:2])) < 1e-7)
        last[0] = now
        return still

    assert wait_until(standing)
    left, right = k.read_position()
    travelled = np.hypot(*(emu.pose[:2] - [0.1, 0.2]))
    assert left == right
    assert left * 0.08e-3 == pytest.approx(travelled, abs=2 * 0.08e-3)


def test_bounds_are_checked_before_and_after_the_wire(emu: KheperaEmulator) -> None:
    k = Khepera2(emu.port, robot=1, retries=1)
    sent = len(emu.received)
    with pytest.raises(RobotIOError, match=r"robot 2 \(/dev/pts/\d+\): left speed 128 outside ±127"):
        k.set_speed(128, 0)
    with pytest.raises(RobotIOError, match="LED 3"):
        k.led(3, 1)
    assert len(emu.received) == sent                              # nothing was sent
    emu.proximity = [2000] * 8                                    # a 10-bit sensor cannot say 2000
    with pytest.raises(RobotIOError, match="outside"):
        k.proximity()
    assert k.stats.garbled == 2


def test_garbled_answers_are_retried_then_raised(emu: KheperaEmulator) -> None:
    k = Khepera2(emu.port, robot=2, retries=2)
    emu.garble = True
    with pytest.raises(RobotIOError, match=rf"robot 3 \({emu.port}\): E failed after 3 tries: garbled"):
        k.read_speed()
    assert k.stats.garbled == 3 and k.stats.retries == 2
    emu.garble = False
    assert k.read_speed() == (0, 0)                               # the link recovers


def test_a_robot_that_stops_answering(emu: KheperaEmulator) -> None:
    k = Khepera2(emu.port, robot=0, retries=1, timeout=0.05)
    emu.mute = True
    with pytest.raises(RobotIOError, match="no answer within the timeout"):
        k.set_speed(3, 3)
    assert k.stats.timeouts == 2
    assert emu.received.count("D,3,3") == 2


def test_a_port_that_disappears(emu: KheperaEmulator) -> None:
    k = Khepera2(emu.port, robot=4)
    assert k.version() == ("5.02", "5.01")
    emu.close()
    with pytest.raises(RobotIOError, match=r"robot 5 .*(link failed|no answer|tries)"):
        k.read_speed()
    with pytest.raises(RobotIOError, match="cannot open"):
        Khepera2("/dev/nonexistent-port", robot=5)
    with pytest.raises(RobotIOError, match="baud"):
        Khepera2(emu.port, baud=1234)


def test_a_port_is_opened_exclusively(emu: KheperaEmulator) -> None:
    """A second driver (another nsb live, a stray terminal program) on a robot's port is refused."""
    first = Khepera2(emu.port, robot=0)
    try:
        with pytest.raises(RobotIOError, match=r"robot 2 .*cannot open the port"):
            Khepera2(emu.port, robot=1)
        assert first.version() == ("5.02", "5.01")
    finally:
        first.close()


def test_the_emulator_drops_and_garbles_replies_when_asked() -> None:
    """Its fault options, drawn from its own generator: every reply dropped (the driver times out
    and retries), every reply garbled (the driver counts it and retries)."""
    for kw, stat in (({"drop": 1.0}, "timeouts"), ({"garble_rate": 1.0}, "garbled")):
        e = KheperaEmulator(**kw, rng=np.random.default_rng(3))   # type: ignore[arg-type]
        try:
            k = Khepera2(e.port, robot=0, retries=1, timeout=0.05)
            with pytest.raises(RobotIOError, match="E failed after 2 tries"):
                k.read_speed()
            assert getattr(k.stats, stat) == 2 and e.received == ["E", "E"]
        finally:
            e.close()


def test_the_emulator_answers_as_a_robot_does() -> None:
    """E reports the measured (lagged) wheel speeds, not the command; N sees the other robots and
    the obstacles of its world where its sensors point; O and K answer in their documented form."""
    from nsbcontrol.io.emulator import EmulatedWorld
    from nsbcontrol.obstacles import Segment

    world = EmulatedWorld(obstacles=[Segment((-0.5, 0.07), (0.5, 0.07))])    # 3.5 cm to its left
    slow = KheperaEmulator((0.0, 0.0, 0.0), wheel_lag=5.0, world=world)
    ahead = KheperaEmulator((0.1, 0.0, np.pi), world=world)                  # 2 cm beyond its front
    try:
        k = Khepera2(slow.port)
        k.set_speed(10, 10)
        left, right = k.read_speed()
        # τ = 5 s: a wheel cannot be at 10 units a moment after the command (within 2.5 s: < 4)
        assert slow.units == (10, 10) and 0 <= left < 4 and 0 <= right < 4
        k.stop()
        prox = k.proximity()

        def reading(gap: float) -> tuple[float, float]:
            """1023 e^(−gap/1 cm), the gap found on rays sampled every 2.5 mm (so up to 2.5 mm short)."""
            return 1023 * np.exp(-gap / 0.01) - 1, 1023 * np.exp(-(gap - 0.0025) / 0.01) + 1

        r = 0.04                                             # the Khepera II is 8 cm across
        lo, hi = reading(0.03)                               # the segment, 7 cm − r from the centre
        assert lo <= prox[0] <= hi
        assert prox[2] > reading(0.1 - 2 * r)[0] * 0.5       # the robot in front (10° off the axis)
        assert prox[5] == 0 and prox[6] == 0 and prox[7] == 0  # nothing right or behind
        assert k.transact("O", fields=8, bounds=(0, 1023)) == [450] * 8
        assert len(k.transact("K", fields=6)) == 6
    finally:
        slow.close()
        ahead.close()


def test_the_lab_check_finds_the_silent_robot(tmp_path: Path) -> None:
    """`nsb robots check` against three emulators and a pose stream, robot 1 silent: its row says
    why, the others pass (firmware, round trip, a spin read back), and the exit code is 1."""
    port = _free_udp_port()
    emus = [KheperaEmulator((0.3 * i, 0.0, 0.0)) for i in range(3)]
    streamer = PoseStreamer(lambda: {i: tuple(e.pose) for i, e in enumerate(emus)}, ("127.0.0.1", port), 0.05)
    emus[1].mute = True
    robots = tmp_path / "robots.yaml"
    robots.write_text(yaml.safe_dump({"robots": {i: {"port": e.port, "timeout": 0.05} for i, e in enumerate(emus)},
                                      "poses": {"port": port}}))
    try:
        out = subprocess.run([sys.executable, "-m", "nsbcontrol", "robots", "check", str(robots), "--listen", "1"],
                             capture_output=True, text=True, timeout=120, env={**os.environ, "COLUMNS": "250"})
    finally:
        streamer.close()
        for e in emus:
            e.close()
    assert out.returncode == 1, out.stdout + out.stderr
    rows = {int(m.group(1)): m.group(0) for m in re.finditer(r"│ (\d) .*", out.stdout)}
    assert "no answer" in rows[1] and "ok" in rows[0] and "ok" in rows[2]
    assert "5.02/5.01" in rows[0] and "1 of 3 robot(s) not ready" in out.stderr
    assert emus[0].received[:2] == ["B", "E"] and "D,3,-3" in emus[0].received and emus[0].units == (0, 0)


def test_datagram_round_trip() -> None:
    poses = {0: (0.1, -0.2, 3.0, 12.5), 3: (1.0, 2.0, -1.0, 12.6)}
    assert decode(encode(poses), 4) == poses
    with pytest.raises(ValueError):
        decode(encode(poses), 3)                  # robot 3 of 3 is out of range


def test_a_large_teams_poses_go_in_datagrams_one_ethernet_frame_each() -> None:
    """2 000 robots' poses (72 kB, more than a datagram holds) in frames of at most 1 472 bytes
    of UDP payload, which together give every pose back."""
    rng = np.random.default_rng(4)
    poses = {i: (*rng.uniform(-5, 5, 3), 7.0) for i in range(2000)}
    parts = datagrams(poses)
    assert len(parts) == -(-2000 // POSES_PER_DATAGRAM) and max(len(d) for d in parts) <= 1472
    back: dict[int, tuple[float, float, float, float]] = {}
    for d in parts:
        back.update(decode(d, 2000))
    assert back == poses
    assert datagrams({}) == [encode({})]


def test_malformed_datagrams_are_counted_and_dropped() -> None:
    src = UdpPoseSource(2)
    sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    good = encode({0: (0.5, 0.6, 0.1, 1.0), 1: (0.7, 0.8, 0.2, 1.0)})
    bad = [b"", b"garbage", b"XXXX" + good[4:], good[:-3], good + b"\x00",
           encode({5: (0.0, 0.0, 0.0, 0.0)}),
           good[:8] + struct.pack("<Idddd", 0, float("nan"), 0, 0, 0) + good[8 + 36:]]
    try:
        for k in range(10):
            for b in bad:
                sock.sendto(b, src.address)
            sock.sendto(encode({0: (0.5 + k, 0.6, 0.1, 1.0 + k), 1: (0.7, 0.8, 0.2, 1.0 + k)}), src.address)
        assert src.wait_for(lambda s: s.datagrams == 10 and s.malformed == 10 * len(bad), timeout=10)
        sample = src.latest()
        np.testing.assert_allclose(sample.poses[0], [9.5, 0.6, 0.1])
        assert np.all(sample.age < 10)
    finally:
        sock.close()
        src.close()


def test_frozen_absurd_and_jumping_poses_are_refused() -> None:
    """A vision system that re-sends its last frame (same pose, same stamp) does not keep a pose
    young; a pose outside the arena, a jump faster than the robot, a stamp going back or far ahead
    are rejected and counted; a sender whose frames come late ages by its stamps."""
    src = UdpPoseSource(2, arena=((-1.0, -1.0), (2.0, 2.0)), max_speed=0.2)
    sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    try:
        t0 = 100.0
        sock.sendto(encode({0: (0.5, 0.5, 0.0, t0), 1: (1.0, 1.0, 0.0, t0)}), src.address)
        assert src.wait_for(lambda s: s.datagrams == 1, timeout=10)
        first = time.monotonic()                                   # after the first frame arrived
        taken = src.latest().age.copy()
        for _ in range(5):                                         # frozen: the same frame again
            sock.sendto(encode({0: (0.5, 0.5, 0.0, t0)}), src.address)
        sock.sendto(encode({0: (1e300, 0.5, 0.0, t0 + 1)}), src.address)     # absurd, finite
        sock.sendto(encode({0: (1.5, 0.5, 0.0, t0 + 1)}), src.address)      # 1 m in 1 s: a jump
        sock.sendto(encode({1: (1.0, 1.0, 0.0, t0 - 1)}), src.address)      # the stamp goes back
        assert src.wait_for(lambda s: s.datagrams == 9, timeout=10)
        rep = src.report()
        assert rep["frozen"] == 5 and rep["rejected: outside the arena"] == 1
        assert rep["rejected: jump"] == 1 and rep["rejected: stamp went back"] == 1
        sample = src.latest()
        np.testing.assert_allclose(sample.poses, [[0.5, 0.5, 0.0], [1.0, 1.0, 0.0]])
        assert np.all(sample.age >= taken)                         # nothing made them younger
        sock.sendto(encode({0: (0.52, 0.5, 0.0, t0 + 0.5)}), src.address)   # 4 cm/s: fine
        assert src.wait_for(lambda s: s.datagrams == 10, timeout=10)
        assert src.latest().poses[0, 0] == 0.52
        # a frame that arrives now but was taken 2 ms of sender time after the first one is as old
        # as that (the first frame fixed the offset between the clocks), not fresh from its arrival
        sock.sendto(encode({1: (1.0, 1.0, 0.0, t0 + 0.002)}), src.address)
        assert src.wait_for(lambda s: s.datagrams == 11, timeout=10)
        now = time.monotonic()
        assert src.latest().age[1] >= now - first - 0.002
        # a frame stamped far in the future (a sender's clock jumped): rejected, so it neither
        # takes robot 0's place nor ages robot 1's pose by 1.8e9 s
        sock.sendto(encode({0: (0.53, 0.5, 0.0, t0 + 1.8e9)}), src.address)
        assert src.wait_for(lambda s: s.datagrams == 12, timeout=10)
        assert src.report()["rejected: stamped in the future"] == 1
        sample = src.latest()
        assert sample.poses[0, 0] == 0.52 and np.all(sample.age < 60)
    finally:
        sock.close()
        src.close()


class Rig:
    """Five emulators at the paper's initial poses, a UDP pose source and a streamer."""

    def __init__(self, seed: int = 7, noise: float = 0.005, port: int | None = None,
                 link_delay: float = 0.0) -> None:
        """``port``: stream to that UDP port for another process to receive (no source here)."""
        self.mission = load_example("paper").model_copy(update={"seed": seed})
        p0 = start_poses(self.mission)
        self.emus = [KheperaEmulator(tuple(p), link_delay=link_delay) for p in p0]
        self.hidden: set[int] = set()
        self.source = UdpPoseSource(5) if port is None else None
        self.port = self.source.address[1] if self.source is not None else port
        self.streamer = PoseStreamer(
            lambda: {i: tuple(e.pose) for i, e in enumerate(self.emus) if i not in self.hidden},
            ("127.0.0.1", self.port), 0.06, noise=noise, rng=np.random.default_rng(1))

    def config(self, **kw: object) -> RobotsFile:
        return RobotsFile.model_validate({"robots": {i: {"port": e.port} for i, e in enumerate(self.emus)},
                                          "poses": {"port": self.port}, **kw})

    def io(self, timeout: float = 0.1) -> SerialRobots:
        assert self.source is not None
        return SerialRobots([Khepera2(e.port, robot=i, timeout=timeout) for i, e in enumerate(self.emus)],
                            self.source)

    def moving(self) -> bool:
        return any(e.units != (0, 0) for e in self.emus)

    def close(self) -> None:
        self.streamer.close()
        if self.source is not None:
            self.source.close()
        for e in self.emus:
            e.close()


@pytest.fixture
def rig():  # type: ignore[no-untyped-def]
    r = Rig()
    yield r
    r.close()


def test_watchdog_stops_every_robot_when_poses_go_stale(rig: Rig, tmp_path: Path) -> None:
    runner = LiveRunner(rig.mission, rig.io(), rig.config(), tmp_path / "run")
    result: dict[str, RunSummary] = {}
    thread = threading.Thread(target=lambda: result.update(s=runner.run(duration=20.0)))
    thread.start()
    assert wait_until(rig.moving, 10)
    rig.streamer.close()                         # the vision system goes silent …
    source = rig.source
    assert source is not None                    # … once its last datagram is in
    assert source.wait_for(lambda s: s.datagrams + s.malformed >= rig.streamer.sent, timeout=10)
    sent_before = [len(e.received) for e in rig.emus]
    thread.join(timeout=15)
    assert not thread.is_alive()
    s = result["s"]
    assert "stale" in str(s.halted) and s.stopped == [0, 1, 2, 3, 4] and s.may_be_moving == []
    limit = runner.stale_after
    for e, k in zip(rig.emus, sent_before, strict=True):
        assert e.units == (0, 0) and e.received[-1] == "D,0,0"
        moves_after = [c for c in e.received[k:] if c.startswith("D,") and c != "D,0,0"]
        # poses stale after `limit`: at most one control period of commands past that
        assert len(moves_after) <= int(np.ceil(limit / runner.T)) + 1
    assert (tmp_path / "run" / "log.parquet").is_file() and (tmp_path / "run" / "summary.json").is_file()


def test_drop_policy_goes_on_without_the_stale_robot(rig: Rig, tmp_path: Path) -> None:
    runner = LiveRunner(rig.mission, rig.io(), rig.config(on_failure="drop"), tmp_path / "run")
    result: dict[str, RunSummary] = {}
    thread = threading.Thread(target=lambda: result.update(s=runner.run(duration=4.0)))
    thread.start()
    assert wait_until(rig.moving, 10)
    rig.hidden.add(4)
    thread.join(timeout=15)
    assert result["s"].halted is None
    assert result["s"].failed == [4]
    assert rig.emus[4].units == (0, 0)


def _run_in_thread(runner: LiveRunner, duration: float) -> tuple[threading.Thread, dict[str, RunSummary]]:
    result: dict[str, RunSummary] = {}
    thread = threading.Thread(target=lambda: result.update(s=runner.run(duration=duration)))
    thread.start()
    return thread, result


def test_a_dead_link_halts_and_the_healthy_robots_are_stopped_first(rig: Rig, tmp_path: Path) -> None:
    """Robot 2 stops answering mid-run: the run halts on its link, every other robot gets its
    D,0,0 before the dead link's last stop try, having had at most a period's commands more than
    the detection takes; the summary names the robots stopped and the one that may still move."""
    runner = LiveRunner(rig.mission, rig.io(), rig.config(), tmp_path / "run")
    thread, result = _run_in_thread(runner, 20.0)
    assert wait_until(rig.moving, 10)
    dead = rig.emus[2]
    dead.mute = True
    muted_at = [len(e.received) for e in rig.emus]
    thread.join(timeout=20)
    assert not thread.is_alive()
    s = result["s"]
    # whichever comes first: its tries' timeouts, or max_late periods without a reply
    assert s.halted is not None and s.halted.count("robot 3") == 1     # index 2, numbered from 1
    assert "no answer" in s.halted or "no reply within the deadline" in s.halted
    assert s.stopped == [0, 1, 3, 4] and s.may_be_moving == [2]
    assert len(s.stop_failures) == 1 and "robot 3" in s.stop_failures[0]
    last_try = dead.received_at[-1]
    for i, e in enumerate(rig.emus):
        if i == 2:
            continue
        assert e.units == (0, 0) and e.received[-1] == "D,0,0"
        assert e.received_at[-1] < last_try                     # healthy first
        moves = [c for c in e.received[muted_at[i]:] if c.startswith("D,") and c != "D,0,0"]
        # detection: the link's 3 tries of 0.1 s, or max_late late periods; then one stop
        assert len(moves) <= runner.config.max_late + 2
    assert runner.io.report()["links"][2]["timeouts"] >= 3


def test_drop_mode_sends_a_dead_link_zero_speeds_until_one_is_confirmed(rig: Rig, tmp_path: Path) -> None:
    """on_failure: drop with a dead link: the run goes on without robot 4, which is sent D,0,0
    every period until its link answers again; then it is confirmed stopped."""
    runner = LiveRunner(rig.mission, rig.io(), rig.config(on_failure="drop"), tmp_path / "run")
    thread, result = _run_in_thread(runner, 6.0)
    assert wait_until(rig.moving, 10)
    rig.emus[4].mute = True
    assert wait_until(lambda: 4 in runner.unconfirmed, 10)
    zeros_before = rig.emus[4].received.count("D,0,0")
    assert wait_until(lambda: rig.emus[4].received.count("D,0,0") >= zeros_before + 2, 10)  # it keeps trying
    rig.emus[4].mute = False
    thread.join(timeout=20)
    s = result["s"]
    assert s.halted is None and s.failed == [4] and 4 not in runner.unconfirmed
    assert rig.emus[4].units == (0, 0) and s.stopped == [0, 1, 2, 3, 4] and s.may_be_moving == []
    after = rig.emus[0].received[-5:]
    assert any(c.startswith("D,") for c in after)              # the others were driven on


def test_drop_mode_with_no_robot_left_halts(rig: Rig, tmp_path: Path) -> None:
    """A vision outage drops every robot: the run halts instead of idling to a clean exit."""
    runner = LiveRunner(rig.mission, rig.io(), rig.config(on_failure="drop"), tmp_path / "run")
    thread, result = _run_in_thread(runner, 20.0)
    assert wait_until(rig.moving, 10)
    rig.hidden.update(range(5))
    thread.join(timeout=20)
    s = result["s"]
    assert s.halted is not None and "no robot left" in s.halted
    assert all(e.units == (0, 0) for e in rig.emus) and s.may_be_moving == []
    assert s.duration < 20.0 and s.duration == pytest.approx(s.loop.steps * 0.2 if s.loop else -1)


@pytest.mark.parametrize("delay, deadline", [(0.15, 0.5), (0.045, 0.1)], ids=["150ms-vs-100ms", "45ms-vs-20ms"])
def test_replies_later_than_the_deadline_are_reported_and_halt(delay: float, deadline: float) -> None:
    """Replies that take longer (within the links' 0.3 s timeout) than the deadline — 150 ms against
    half the period, or a Bluetooth-like 45 ms against a tenth of it: every robot is late every
    period; after max_late periods the run halts saying so, the summary counts them, and the stops
    (answered, if late) are confirmed. The poses may be 10 periods old here: this is about replies,
    and late in a long test session a pause of the test process (0.35 s once in five full runs)
    could halt it for a stale pose first (the watchdog tests hold that limit)."""
    rig = Rig(link_delay=delay)
    try:
        runner = LiveRunner(rig.mission, rig.io(timeout=0.3),
                            rig.config(reply_deadline=deadline, stale_periods=10.0),
                            Path(tempfile.mkdtemp()) / "run")
        s = runner.run(duration=10.0)
    finally:
        rig.close()
    ms = round(deadline * 200)
    assert s.halted is not None and f"no reply within the deadline ({ms} ms) 3 periods in a row" in s.halted
    assert min(s.io["late_replies"]) >= 3 and s.may_be_moving == [] and s.stopped == [0, 1, 2, 3, 4]
    assert all(e.units == (0, 0) and e.received[-1] == "D,0,0" for e in rig.emus)


def _free_udp_port() -> int:
    with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as s:
        s.bind(("127.0.0.1", 0))
        return int(s.getsockname()[1])


@pytest.mark.parametrize("sig", [signal.SIGINT, signal.SIGTERM, signal.SIGHUP, signal.SIGQUIT],
                         ids=["SIGINT", "SIGTERM", "SIGHUP", "SIGQUIT"])
def test_signals_send_zero_speeds_to_every_robot(tmp_path: Path, sig: int) -> None:
    rig = Rig(port=_free_udp_port())
    robots = tmp_path / "robots.yaml"
    robots.write_text(yaml.safe_dump(rig.config().model_dump()))
    proc = subprocess.Popen([sys.executable, "-m", "nsbcontrol", "live", "paper", "--robots", str(robots),
                             "--out", str(tmp_path / "run")], stdout=subprocess.PIPE, stderr=subprocess.PIPE,
                            text=True, env={**os.environ, "COLUMNS": "120"})
    try:
        moved = wait_until(lambda: rig.moving() or proc.poll() is not None, 60) and rig.moving()
        if not moved:
            proc.kill()
            pytest.fail(f"the live runner never moved the robots: {proc.communicate()[1]}")
        proc.send_signal(sig)
        _, err = proc.communicate(timeout=30)
    finally:
        if proc.poll() is None:
            proc.kill()
            proc.communicate()            # reaped, its pipes closed: nothing leaks into the next test
        rig.close()
    assert proc.returncode == 1
    assert "Traceback" not in err
    assert f"stopped by {signal.Signals(sig).name}" in err and "confirmed stopped" in err
    for e in rig.emus:
        assert e.units == (0, 0) and e.received[-1] == "D,0,0"
    assert (tmp_path / "run" / "log.parquet").is_file()


def test_start_checks_refuse_to_move_without_poses(rig: Rig, tmp_path: Path) -> None:
    rig.streamer.close()                              # nothing more is sent …
    runner = LiveRunner(rig.mission, rig.io(), rig.config(start_timeout=0.5), tmp_path / "run")
    source = rig.source
    assert source is not None                         # … and everything sent has been received
    assert source.wait_for(lambda s: s.datagrams + s.malformed >= rig.streamer.sent, timeout=10)
    assert wait_until(lambda: bool(np.all(source.latest().age > 2 * runner.stale_after)))
    s = runner.run(duration=2.0)
    assert s.halted is not None and re.search(r"no fresh pose .* nothing was moved", s.halted)
    assert all(not any(c.startswith("D,") and c != "D,0,0" for c in e.received) for e in rig.emus)
    # the run still leaves its summary: no step, every robot confirmed stopped
    back = RunSummary.load(tmp_path / "run" / "summary.json")
    assert back.halted == s.halted and back.duration == 0.0 and back.stopped == [0, 1, 2, 3, 4]


class Replay(RobotIO):
    """An in-memory world that plays back a simulation's measured poses, one step per command,
    and keeps what it was sent: no ports, no sockets, no clock."""

    def __init__(self, measured: np.ndarray, age: np.ndarray) -> None:
        self.measured, self.age, self.k, self.n = measured, age, 0, measured.shape[1]
        self.sent: list[np.ndarray] = []
        self.stops = 0

    def poses(self) -> PoseSample:
        k = min(self.k, len(self.measured) - 1)
        return PoseSample(self.measured[k].copy(), np.zeros(self.n), self.age[k].copy())

    def send(self, command: Command, robots: np.ndarray | None = None) -> None:
        if robots is None or robots[0] == 0:      # the live runner sends robot by robot
            self.sent.append(command.actuators.copy())
            self.k += 1

    def stop(self, robots: np.ndarray | None = None,
             suspect: frozenset[int] = frozenset()) -> list[RobotIOError]:
        self.stops += 1
        return []


def test_live_driver_on_the_simulations_poses_gives_the_simulations_log(tmp_path: Path) -> None:
    """Sim and live run on one loop driver: fed the poses the simulator measured, the live runner
    (a fake clock, an in-memory world) computes the same commands and logs the same rows."""
    mission = load_example("paper").model_copy(update={"duration": 60.0})
    sim = simulate(mission, engine="loop")     # the live runner's loop, bit for bit
    assert sim.log.age is not None
    world = Replay(sim.log.measured, sim.log.age)
    config = RobotsFile.model_validate({"robots": {i: {"port": f"/dev/null{i}"} for i in range(5)}})
    summary = LiveRunner(mission, world, config, tmp_path / "live").run(clock=FakeClock())
    live = pq.read_table(tmp_path / "live" / "log.parquet")
    simt = sim.log.table()
    assert live.num_rows == simt.num_rows == 300 * 5
    for name in ("t", "x_measured", "y_measured", "theta_measured", "u_x", "u_y", "v", "omega",
                 "wheel_left_units", "wheel_right_units", "robot_error.rigid_formation",
                 "error.barycenter", "robot_error.obstacle_avoidance", "active_obstacles", "phase",
                 "pose_age"):
        assert live.column(name).equals(simt.column(name)), name
    assert live.column("x").null_count == live.num_rows           # a live run has no true poses
    np.testing.assert_array_equal(np.array(world.sent), sim.log.wheels)
    assert world.stops == 1 and summary.halted is None
    # the phases converge on the measured poses where the world has no truth
    assert summary.phases[0].reached_at is not None and summary.phases[1].event == "formation"


def test_live_run_in_real_time_against_emulators(rig: Rig, tmp_path: Path) -> None:
    """A short real-time smoke test: five emulators, the streamer, the wall clock."""
    summary = LiveRunner(rig.mission, rig.io(), rig.config(), tmp_path / "live").run(duration=4.0)
    sim = simulate(rig.mission)
    live_table = pq.read_table(tmp_path / "live" / "log.parquet")
    assert live_table.num_rows == 20 * 5
    live_f = np.asarray(live_table.column("robot_error.rigid_formation").to_numpy(zero_copy_only=False))
    sim_f = sim.log.levels["rigid_formation"].robot_error
    # the same start, noise and timing of another kind: errors of about 1 m agree to 10 cm
    assert np.nanmax(np.abs(live_f.reshape(20, 5)[19] - sim_f[19])) < 0.1
    assert summary.halted is None and summary.loop is not None and summary.loop.steps == 20
    from nsbcontrol.viz import render

    written = render(tmp_path / "live")                 # nsb report works on a live run folder
    assert (tmp_path / "live" / "report.html") in written
    # it says what was run, beside what the mission asked
    assert "4 s (of the mission&#x27;s 100 s)" in (tmp_path / "live" / "report.html").read_text() or \
        "4 s (of the mission's 100 s)" in (tmp_path / "live" / "report.html").read_text()


WARM = """
import sys
import numpy as np
from pathlib import Path
import nsbcontrol.live as live
from nsbcontrol.mission import load_example
from nsbcontrol.robotio import FakeClock, PoseSample, RobotIO
from nsbcontrol.sim.result import start_poses

class Still(RobotIO):
    n = 5
    def __init__(self, p): self.p = p
    def poses(self): return PoseSample(self.p.copy(), np.zeros(5), np.zeros(5))
    def send(self, command, robots=None): pass
    def stop(self, robots=None, suspect=frozenset()): return []

real = live.run_loop
def watched(*args, **kw):
    before = set(sys.modules)
    done = real(*args, **kw)
    print("NEW", sorted(set(sys.modules) - before))
    return done
live.run_loop = watched
m = load_example("paper").model_copy(update={"duration": 3.0})
config = live.RobotsFile.model_validate({"robots": {i: {"port": f"/dev/x{i}"} for i in range(5)}})
live.LiveRunner(m, Still(start_poses(m)), config, Path(sys.argv[1])).run(clock=FakeClock())
"""


def test_the_loop_never_imports_a_module_while_robots_move(tmp_path: Path) -> None:
    """In a fresh process (nothing imported yet by other tests), the warm-up before the first
    command loads everything the loop uses: no module is imported while the loop runs (a lazy
    import, like pyarrow at the first log flush, stalled a real loop for up to 0.35 s)."""
    out = subprocess.run([sys.executable, "-c", WARM, str(tmp_path / "run")], capture_output=True, text=True,
                         timeout=300, env={**os.environ, "MPLBACKEND": "Agg"})
    assert out.returncode == 0, out.stderr
    assert "NEW []" in out.stdout, out.stdout


def test_ros2_message_mapping_without_ros() -> None:
    """The ROS 2 transport's mapping, checked on plain objects shaped like the messages."""
    from types import SimpleNamespace as NS

    from nsbcontrol.export.ros_msgs import pose_stamped
    from nsbcontrol.io.ros2 import pose_from_msg, twist_fields

    for theta in (-3.0, -0.5, 0.0, 1.2, 3.1):
        d = pose_stamped(12.25, 0.4, -0.7, theta)
        msg = NS(header=NS(stamp=NS(**d["header"]["stamp"])),
                 pose=NS(position=NS(**d["pose"]["position"]), orientation=NS(**d["pose"]["orientation"])))
        x, y, th, st = pose_from_msg(msg)
        assert (x, y, st) == (0.4, -0.7, 12.25)
        assert np.angle(np.exp(1j * (th - theta))) == pytest.approx(0.0, abs=1e-12)
    tw = twist_fields(0.12, -0.5)
    assert tw["linear"] == {"x": 0.12, "y": 0.0, "z": 0.0} and tw["angular"]["z"] == -0.5


def test_ros2_transport_without_rclpy_is_one_clear_error(monkeypatch: pytest.MonkeyPatch) -> None:
    from nsbcontrol.io.ros2 import Ros2Robots

    monkeypatch.setitem(sys.modules, "rclpy", None)       # as on a machine without ROS 2
    with pytest.raises(RobotIOError, match=r"needs rclpy and its messages \(.*rclpy.*\): pip install "
                                           r"'nsbcontrol\[ros2\]'"):
        Ros2Robots(5)
    monkeypatch.delitem(sys.modules, "rclpy")
    monkeypatch.setitem(sys.modules, "geometry_msgs", None)   # rclpy there, a message package not
    monkeypatch.setitem(sys.modules, "geometry_msgs.msg", None)
    with pytest.raises(RobotIOError, match=r"\(.*geometry_msgs.*\)"):               # the cause is named
        Ros2Robots(5)


def test_core_never_imports_ros() -> None:
    code = "import sys, nsbcontrol, nsbcontrol.sim, nsbcontrol.live; print('rclpy' in sys.modules)"
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=120)
    assert out.stdout.strip() == "False", out.stderr


def test_import_and_simulate_without_termios_and_fcntl() -> None:
    """As on Windows: no termios, no fcntl. The package imports, simulates and writes a run folder,
    and no transport module is loaded until a live run asks for one."""
    code = """
import sys, tempfile
sys.modules["termios"] = sys.modules["fcntl"] = sys.modules["tty"] = None   # import raises ImportError
import nsbcontrol
from nsbcontrol.mission import load_example
from nsbcontrol.run.folder import write_run
m = load_example("paper").model_copy(update={"duration": 2.0})
result = nsbcontrol.simulate(m)
write_run(result, tempfile.mkdtemp())
import nsbcontrol.cli, nsbcontrol.live
print(len(result.log.t), sorted(k for k in sys.modules if k.startswith("nsbcontrol.io")))
"""
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=300,
                         env={**os.environ, "MPLBACKEND": "Agg"})
    assert out.returncode == 0, out.stderr
    assert out.stdout.split() == ["10", "[]"]


def test_a_killed_live_run_keeps_a_readable_log(tmp_path: Path) -> None:
    """SIGKILL mid-run: log.parquet is rewritten atomically every second, so it stays readable."""
    import pyarrow.parquet as pq

    rig = Rig(port=_free_udp_port())
    robots = tmp_path / "robots.yaml"
    robots.write_text(yaml.safe_dump(rig.config().model_dump()))
    log = tmp_path / "run" / "log.parquet"
    errors = (tmp_path / "stderr.txt").open("w")
    proc = subprocess.Popen([sys.executable, "-m", "nsbcontrol", "live", "paper", "--robots", str(robots),
                             "--out", str(tmp_path / "run")], stdout=subprocess.DEVNULL, stderr=errors)
    try:
        def rows() -> int:
            try:
                return pq.read_metadata(log).num_rows
            except (OSError, ValueError):
                return 0
        assert wait_until(lambda: rows() >= 5 * 10, 60), (tmp_path / "stderr.txt").read_text()
        proc.kill()
        proc.wait(timeout=10)
    finally:
        if proc.poll() is None:
            proc.kill()
            proc.wait(timeout=10)
        errors.close()
        rig.close()
    table = pq.read_table(log)
    t = np.unique(table.column("t").to_numpy())
    np.testing.assert_allclose(np.diff(t), 0.2, atol=1e-9)       # contiguous steps from t = 0
    assert t[0] == 0.0 and table.num_rows == 5 * len(t)
    # no summary: `nsb report` rebuilds it from the log, cut at its last step, every robot
    # possibly moving (nobody confirmed they stopped), and draws the report
    folder = tmp_path / "run"
    assert not (folder / "summary.json").exists()
    out = subprocess.run([sys.executable, "-m", "nsbcontrol", "report", str(folder)], capture_output=True,
                         text=True, timeout=300, env={**os.environ, "MPLBACKEND": "Agg"})
    assert out.returncode == 0, out.stderr
    assert f"warning: {folder}: no summary.json (the live run was killed); rebuilt from its log, cut at " \
           f"t = {t[-1]:g} s" in " ".join(out.stderr.split())
    from nsbcontrol.run.summary import RunSummary

    summary = RunSummary.load(folder / "summary.json")
    assert summary.live and summary.halted.startswith(f"cut at t = {t[-1]:g} s")
    assert summary.may_be_moving == [0, 1, 2, 3, 4] and (folder / "report.html").is_file()
    assert summary.duration == pytest.approx(len(t) * 0.2)
    # the monitor replayed on the measured poses: the closest robots' distance is the log's
    xy = table.to_pandas().pivot(index="t", columns="robot", values=["x_measured", "y_measured"])
    pts = np.stack([xy["x_measured"].to_numpy(), xy["y_measured"].to_numpy()], axis=2)
    gaps = np.linalg.norm(pts[:, :, None] - pts[:, None, :], axis=3) + np.eye(5)[None] * 1e9
    assert summary.min_robot_distance is not None
    assert summary.min_robot_distance.value == pytest.approx(gaps.min(), abs=1e-9)     # centre to centre


@pytest.mark.parametrize("robots, expect", [
    pytest.param({"robots": {i: {"topic": f"/robot{i}"} for i in range(5)}},
                 r"needs rclpy and its messages .*: pip install 'nsbcontrol\[ros2\]'",
                 marks=pytest.mark.skipif(importlib.util.find_spec("rclpy") is not None,
                                          reason="this case is about a machine without rclpy")),
    ({"robots": {0: {"port": "/dev/a", "topic": "/robot0"}}}, "robot 0: give exactly one of port or topic"),
    ({"robots": {0: {"port": "/dev/a"}, 1: {"topic": "/robot1"}}}, "not a mix"),
    ({"robots": {0: {"port": "/dev/a"}}}, r"no port for robot\(s\) \[1, 2, 3, 4\]"),
    ({"robots": {i: {"port": f"/dev/nope{i}"} for i in range(5)}}, r"robot 1 \(/dev/nope0\): cannot open the port"),
    ({"robots": {}, "stale_periods": -1}, "stale_periods"),
    ({"robots": {0: {"port": "/dev/a"}, 1: {"port": "/dev/a"}, 2: {"port": "/dev/c"}, 3: {"port": "/dev/d"},
                 4: {"port": "/dev/e"}}}, "robots 0 and 1 are both on /dev/a: one link per robot"),
    ({"robots": {**{i: {"port": f"/dev/p{i}"} for i in range(5)}, 7: {"port": "/dev/p7"}}},
     r"robots\.yaml:\d+: robots: robot\(s\) \[7\] are not in the mission \(its robots are 0 … 4\)"),
    ({"robots": {**{i: {"port": f"/dev/p{i}"} for i in range(5)}, -1: {"port": "/dev/pm"}}},
     r"robot\(s\) \[-1\] are not in the mission"),
    ("robots:\n  0: {port: /dev/p0}\n  1: {port: /dev/p1}\n  0: {port: /dev/p9}\n",
     r"robots\.yaml:4: the key '0' appears twice \(also on line 2\)"),
    ("robots: &r [*r]\n", "an alias refers to a node that contains it"),
    *[({"robots": {i: {"topic": bad if i == 0 else f"/robot{i}"} for i in range(5)}},
       rf"robots\.0: topic '{re.escape(bad)}' is not a valid ROS 2 name")
      for bad in ("/robot0/", "/robot 0", "0robot", "~/r0")],
    ({"robots": {i: {"topic": f"/robot{i}"} for i in range(5)}, "ros": {"node_name": "my node"}},
     "node_name 'my node' is not a valid ROS 2 node name"),
], ids=["ros2-without-rclpy", "port-and-topic", "mixed", "missing-robots", "missing-port", "bad-field",
        "two-robots-one-port", "robot-not-in-mission", "negative-robot", "duplicated-key", "recursive-alias",
        "topic-trailing-slash", "topic-space", "topic-digit", "topic-private", "node-name"])
def test_bad_robots_file_exits_2(tmp_path: Path, robots: dict[str, object] | str, expect: str) -> None:
    path = tmp_path / "robots.yaml"
    path.write_text(robots if isinstance(robots, str) else yaml.safe_dump(robots))
    env = {**os.environ, "COLUMNS": "200"}
    out = subprocess.run([sys.executable, "-m", "nsbcontrol", "live", "paper", "--robots", str(path),
                          "--out", str(tmp_path / "run")], capture_output=True, text=True, timeout=120, env=env)
    assert out.returncode == 2, out.stdout + out.stderr
    assert "Traceback" not in out.stderr
    assert re.search(expect, out.stderr), out.stderr

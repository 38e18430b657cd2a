"""Degenerate geometry gives finite outputs; bad arguments raise the project's errors with names."""

from __future__ import annotations

from typing import Any

import numpy as np
import pytest

from nsbcontrol import (
    ArgumentError,
    CompositionError,
    NSBError,
    TaskDefinitionError,
    compose,
    formations,
    nsb_velocity,
)
from nsbcontrol.obstacles import Circle, Point, Polygon, Segment
from nsbcontrol.tasks import Barycenter, ObstacleAvoidance, RigidFormation


def _paper_like(n: int, obstacles=(), activation: str = "advancing"):  # type: ignore[no-untyped-def]
    return [ObstacleAvoidance(list(obstacles), 0.16, 0.5, avoid_robots=True, activation=activation),  # type: ignore[arg-type]
            Barycenter((0.8, 1.5)), RigidFormation(formations.line(n, 0.3, -0.4))]


@pytest.mark.parametrize("path", ["fast", "dense"])
def test_single_robot(path: str) -> None:
    v = nsb_velocity(_paper_like(1), np.array([[0.3, 0.2]]), path=path)  # type: ignore[arg-type]
    np.testing.assert_allclose(v, [[0.5, 1.3]])        # formation of one robot is void


@pytest.mark.parametrize("path", ["fast", "dense"])
def test_robot_on_a_point_obstacle_is_pushed_along_plus_x(path: str) -> None:
    stack = [ObstacleAvoidance([Point((0.3, 0.2))], 0.16, 0.5, activation="distance")]
    v = nsb_velocity(stack, np.array([[0.3, 0.2]]), path=path)  # type: ignore[arg-type]
    np.testing.assert_allclose(v, [[0.08, 0.0]])


@pytest.mark.parametrize("path", ["fast", "dense"])
def test_coincident_robots_are_pushed_apart(path: str) -> None:
    p = np.array([[0.3, 0.2], [0.3, 0.2], [1.0, 1.0]])
    stack = [ObstacleAvoidance([], 0.16, 0.5, avoid_robots=True, activation="distance")]
    v = nsb_velocity(stack, p, path=path)  # type: ignore[arg-type]
    np.testing.assert_allclose(v, [[-0.08, 0], [0.08, 0], [0, 0]])
    full = nsb_velocity(_paper_like(3), p, path=path)  # type: ignore[arg-type]
    assert np.all(np.isfinite(full)) and full[1, 0] - full[0, 0] > 0


@pytest.mark.parametrize("path", ["fast", "dense"])
def test_zero_length_segment_acts_as_a_point(path: str) -> None:
    p = np.array([[0.4, 0.2], [0.3, 0.3]])
    seg = nsb_velocity(_paper_like(2, [Segment((0.35, 0.2), (0.35, 0.2))]), p, path=path)  # type: ignore[arg-type]
    pt = nsb_velocity(_paper_like(2, [Point((0.35, 0.2))]), p, path=path)  # type: ignore[arg-type]
    np.testing.assert_allclose(seg, pt, atol=1e-15)


@pytest.mark.parametrize("path", ["fast", "dense"])
@pytest.mark.parametrize("obstacle", [Polygon([[0, 0], [1, 0], [1, 1], [0, 1]]), Circle((0.5, 0.5), 0.5)])
def test_robot_inside_a_solid_is_pushed_out(path: str, obstacle) -> None:  # type: ignore[no-untyped-def]
    p = np.array([[0.5, 0.9]])              # 0.1 from the top edge, inside
    stack = [ObstacleAvoidance([obstacle], 0.16, 0.5), Barycenter((0.5, 0.0))]   # pulled further in
    v = nsb_velocity(stack, p, path=path)  # type: ignore[arg-type]
    np.testing.assert_allclose(v, [[0.0, 0.5 * (0.16 + 0.1)]])   # out at λ (d − σ), σ = −0.1


@pytest.mark.parametrize("call, match", [
    (lambda: nsb_velocity(_paper_like(5), np.zeros((5, 3))), "positions: expected an array of shape"),
    (lambda: nsb_velocity(_paper_like(5), np.zeros((4, 2))), "positions: expected 5 robots"),
    (lambda: nsb_velocity(_paper_like(2), [[0, 0], [np.nan, 1]]), r"positions: expected finite values"),
    (lambda: nsb_velocity(_paper_like(2), "x"), "positions"),
    (lambda: nsb_velocity([], np.zeros((2, 2))), "stack"),
    (lambda: nsb_velocity([object()], np.zeros((2, 2))), r"stack\[0\]"),  # type: ignore[list-item]
    (lambda: nsb_velocity(_paper_like(2), np.zeros((2, 2)), composition="best"), "composition"),  # type: ignore[arg-type]
    (lambda: nsb_velocity(_paper_like(2), np.zeros((2, 2)), path="gpu"), "path"),  # type: ignore[arg-type]
    (lambda: nsb_velocity(_paper_like(2), np.zeros((2, 2)), t=np.inf), "t: expected a finite time"),
    (lambda: nsb_velocity(_paper_like(2), np.zeros((2, 2)), t=10**400), "t: expected a finite time"),
    (lambda: nsb_velocity(_paper_like(2), np.zeros((2, 2)), t="1.0"), "t: expected a finite time"),  # type: ignore[arg-type]
    (lambda: compose(_paper_like(2), np.zeros((2, 2)), t=None), "t: expected a finite time"),  # type: ignore[arg-type]
    (lambda: nsb_velocity(_paper_like(2), np.zeros((2, 2)), damping=-1.0), "damping.mu"),
    (lambda: Barycenter((0, 0), gain=-1), "Barycenter.gain: expected a finite number > 0"),
    (lambda: Barycenter((0, 0), gain=[1, -2]), "Barycenter.gain: expected gains > 0"),
    (lambda: Barycenter((0, 0, 1)), r"Barycenter.target: expected an array of shape \(2,\)"),
    (lambda: Barycenter(lambda t: (0, 0, 0)), "Barycenter.target"),
    (lambda: RigidFormation(np.zeros((3, 2)), gain=np.ones(5)), "RigidFormation.gain: expected a scalar or 6 entries"),
    (lambda: RigidFormation(np.zeros((3,))), "RigidFormation.offsets"),
    (lambda: ObstacleAvoidance([], safety_distance=-0.1), "ObstacleAvoidance.safety_distance: expected a finite number > 0"),
    (lambda: ObstacleAvoidance([], gain=[0.5, 0.5]), "ObstacleAvoidance.gain"),
    (lambda: ObstacleAvoidance([(0, 0)]), r"ObstacleAvoidance.obstacles\[0\]"),  # type: ignore[list-item]
    (lambda: ObstacleAvoidance([], activation="always"), "ObstacleAvoidance.activation"),  # type: ignore[arg-type]
    (lambda: formations.line(0, 0.3), "n: expected an integer"),
    (lambda: formations.line(3, -0.3), "spacing"),
    (lambda: formations.polygon(4), "radius/side"),
    (lambda: formations.permute(formations.line(3, 0.3), [0, 0, 1]), "permutation"),
    (lambda: formations.explicit([[0, 0]], n=2), "offsets: expected 2 rows"),
])
def test_bad_arguments_raise_project_errors(call, match: str) -> None:  # type: ignore[no-untyped-def]
    with pytest.raises(NSBError, match=match) as info:
        call()
    assert isinstance(info.value, ArgumentError | CompositionError | TaskDefinitionError)


def test_keep_heap_takes_only_a_byte_count() -> None:
    from nsbcontrol.heap import keep_heap

    for bad in (-1, 2**30, 1.5, True, "64M"):
        with pytest.raises(ArgumentError, match="pad"):
            keep_heap(bad)  # type: ignore[arg-type]


_FAULTS = """
import resource, sys
import numpy as np
from nsbcontrol import formations, nsb_velocity
from nsbcontrol.heap import keep_heap
from nsbcontrol.obstacles import Segment
from nsbcontrol.tasks import Barycenter, ObstacleAvoidance, RigidFormation

n = 30000
p = np.random.default_rng(0).uniform(0, 0.25 * n ** 0.5, (n, 2))
stack = [ObstacleAvoidance([Segment((0.45, 1.0), (0.75, 1.0))], 0.16, 0.5, avoid_robots=True),
         Barycenter((0.8, 1.5)), RigidFormation(formations.line(n, 0.3, -0.4))]

def faults():
    for _ in range(3):
        nsb_velocity(stack, p)
    f0 = resource.getrusage(resource.RUSAGE_SELF).ru_minflt
    for _ in range(10):
        nsb_velocity(stack, p)
    return (resource.getrusage(resource.RUSAGE_SELF).ru_minflt - f0) / 10

import ctypes, ctypes.util
mallopt = ctypes.CDLL(ctypes.util.find_library("c")).mallopt
mallopt(-3, 128 * 1024)     # glibc's defaults, fixed: M_MMAP_THRESHOLD and M_TRIM_THRESHOLD of
mallopt(-1, 128 * 1024)     # 128 kB, whatever the imports and the compiler allocated before
before = faults()
took = keep_heap()
print(before, took, faults())
"""


def test_keep_heap_stops_a_large_step_faulting_in_fresh_pages() -> None:
    """In a new process: the steps of 30 000 robots fault pages in at every call under glibc's
    default thresholds (which return their memory at once); once the heap is kept, they reuse it
    (no fresh pages). Off glibc, keep_heap says it did nothing."""
    import platform
    import subprocess
    import sys

    from nsbcontrol.heap import keep_heap

    if platform.system() != "Linux" or platform.libc_ver()[0] != "glibc":
        assert keep_heap() is False
        return
    out = subprocess.run([sys.executable, "-c", _FAULTS], capture_output=True, text=True, check=True,
                         timeout=300).stdout.split()
    before, took, after = float(out[0]), out[1] == "True", float(out[2])
    assert took and before > 100, before        # ~850 here: ~3.4 MB faulted in a call
    assert after < 0.02 * before, (before, after)


_IMPORTING = """
import gc, sys
from nsbcontrol.startup import importing, own
collected = []
gc.callbacks.append(lambda phase, info: collected.append(info["generation"]) if phase == "stop" else None)
with importing():           # not a process of nsbcontrol's own: nothing changes
    print(gc.isenabled(), gc.get_freeze_count())
own()
frozen = gc.get_freeze_count()
with importing():
    during = gc.isenabled()
    collected.clear()
    made = [[i] for i in range(20_000)]     # would set off dozens of collections
print(during, len(collected), gc.isenabled(), gc.get_freeze_count() - frozen - len(made))
gc.disable()
with importing():
    pass
print(gc.isenabled())
"""


def test_a_commands_imports_set_off_no_collection_and_are_left_out_of_later_ones() -> None:
    """In a new process (freezing is for the whole process): outside a process of nsbcontrol's
    own, ``importing()`` changes nothing; inside one, 20 000 new lists set off no collection,
    and afterwards the collector is on again and every one of them is frozen; a collector that
    was off stays off."""
    import subprocess
    import sys

    out = subprocess.run([sys.executable, "-c", _IMPORTING], capture_output=True, text=True, check=True,
                         timeout=120).stdout.split()
    assert out[:2] == ["True", "0"], out
    assert out[2:5] == ["False", "0", "True"], out
    assert int(out[5]) >= 0, out            # the lists and whatever else existed
    assert out[6] == "False", out


_LEAVE = """
import atexit, sys, threading
from nsbcontrol.startup import leave
atexit.register(lambda: print("atexit ran", end=""))
print("buffered ", end="")           # still in stdout's buffer: leave() must flush it
if sys.argv[1] == "thread":          # alive until Python's own shutdown begins, which then waits for it
    threading.Thread(target=lambda: (threading.main_thread().join(), print(" thread done", end=""))).start()
leave(sys.argv[2] if sys.argv[2].startswith("msg") else int(sys.argv[2]))
"""


@pytest.mark.parametrize(("how", "code", "status"), [("plain", "0", 0), ("plain", "3", 3),
                                                     ("plain", "msg: no", 1), ("thread", "2", 2)])
def test_the_console_script_ends_as_sys_exit_would(how: str, code: str, status: int) -> None:
    """``startup.leave`` (the end of the ``nsb`` console script): the exit status ``sys.exit``
    gives, atexit handlers run and buffered output written; with a thread Python waits for, it
    waits for it."""
    import subprocess
    import sys

    out = subprocess.run([sys.executable, "-c", _LEAVE, how, code], capture_output=True, text=True,
                         timeout=120)
    assert out.returncode == status, out
    assert out.stdout.startswith("buffered ") and out.stdout.endswith("atexit ran"), out.stdout
    assert ("thread done" in out.stdout) == (how == "thread"), out.stdout
    assert out.stderr.strip() == (code if code.startswith("msg") else ""), out.stderr


def _api_misuse() -> dict[str, tuple[Any, str]]:
    from nsbcontrol import formations, simulate
    from nsbcontrol.mission import load_example, load_mission, loads_mission
    from nsbcontrol.studies import study
    from nsbcontrol.tasks import Barycenter

    m = load_example("paper")
    return {
        "load_mission(42)": (lambda: load_mission(42), "expected the path of a mission file, got int"),
        "loads_mission(bytes)": (lambda: loads_mission(b"duration: 1"), "expected the YAML text"),
        "simulate('x')": (lambda: simulate("x"), "mission: expected a Mission"),
        "simulate(None)": (lambda: simulate(None), "mission: expected a Mission"),
        "simulate(rng=5)": (lambda: simulate(m, rng=5), "rng: expected a numpy.random.Generator"),
        "study(seeds='10:5')": (lambda: study(m, "10:5", workers=0), "seeds: expected a list or range"),
        "study(seeds=[])": (lambda: study(m, [], workers=0), "seeds: no seeds"),
        "study(seeds=[-1])": (lambda: study(m, [-1], workers=0), r"seeds: expected whole numbers ≥ 0, got -1"),
        "study(seeds=[3, 3])": (lambda: study(m, [3, 3], workers=0), "1 repeated"),
        "study('paper')": (lambda: study("paper", [0], workers=0), "study: expected a Mission"),
        "line(10**12)": (lambda: formations.line(10**12, 0.3), "n: expected an integer number of robots from 1"),
        "Barycenter(gain=[1, 2, 3])": (lambda: Barycenter([0, 0], gain=[1, 2, 3]),
                                       r"Barycenter.gain: expected a scalar or 2 entries"),
        "compose(complex)": (lambda: compose([Barycenter([0, 0])], np.zeros((2, 2)) + 1j),
                             "positions: expected an array of real numbers"),
    }


@pytest.mark.parametrize("case", list(_api_misuse()))
def test_api_misuse_raises_the_projects_error_naming_the_argument(case: str) -> None:
    from nsbcontrol.errors import NSBError

    call, message = _api_misuse()[case]
    with pytest.raises(NSBError, match=message):
        call()


def test_study_seeds_beyond_the_limit_are_refused_before_anything_is_made() -> None:
    from nsbcontrol.errors import NSBError
    from nsbcontrol.studies import MAX_SEEDS, parse_seeds

    with pytest.raises(NSBError, match=rf"--seeds 0:1000000000000: 1000000000000 seeds; a study runs at most {MAX_SEEDS}"):
        parse_seeds("0:1000000000000")
    assert parse_seeds("3:6") == [3, 4, 5]


def test_a_plug_in_tasks_wrong_shapes_are_named_with_their_task_and_level() -> None:
    """A task whose Jacobian has a column too many, or whose sigma has an entry too many: one
    line naming the level, the task and the shape expected, in every composition."""
    from nsbcontrol import compose, formations
    from nsbcontrol.errors import TaskDefinitionError
    from nsbcontrol.tasks import Barycenter, RigidFormation, Task

    class WideJ(Task):
        def sigma(self, p: np.ndarray) -> np.ndarray:
            return p[:1, 0].copy()

        def jacobian(self, p: np.ndarray) -> np.ndarray:
            return np.zeros((1, 2 * len(p) + 1))

    class LongSigma(WideJ):
        def sigma(self, p: np.ndarray) -> np.ndarray:
            return p[:2, 0].copy()

        def jacobian(self, p: np.ndarray) -> np.ndarray:
            return np.eye(1, 2 * len(p))

    p = np.array([[0.0, 0.0], [0.3, 0.0], [0.6, 0.0]])
    for task, expected in [(WideJ(name="lead"), r"stack\[1\] WideJ 'lead'\.jacobian: expected an array of shape "
                                                r"\(m, 6\) for 3 robots.*got shape \(1, 7\)"),
                           (LongSigma(), r"stack\[1\] LongSigma\.sigma: expected an array of shape \(1,\).*"
                                         r"got shape \(2,\)")]:
        for composition in ("nsb", "strict"):
            with pytest.raises(TaskDefinitionError, match=expected):
                compose([Barycenter((0.5, 0.5)), task, RigidFormation(formations.line(3, 0.3))], p,
                        composition=composition)

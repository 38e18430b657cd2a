"""Benchmark (not a test): median time of one nsb_velocity call, fast path against the dense generic path.

The paper's task stack (obstacle avoidance with robot avoidance on > barycenter > line formation),
one static segment, robots spread at the density of the paper's platoon so that robot–robot
avoidance tasks are active. Four columns are measured side by side in one run:

* fast      — closed forms + the compiled obstacle kernel (the default);
* numpy     — the same closed forms with the numpy reference obstacle path (compiled=False),
              the baseline that shows whether the compiled kernel pays;
* dense     — the generic path: SVD pseudo-inverses of every level (where it fits);
* orca      — one step of RVO2 (pyrvo, the ORCA that IR-SIM ships; with the ``orca`` extra) for the
              same robots: the cost of a peer's collision-avoidance step, as a yardstick.

Then the peers as their users run them, at n = 5, 50, 200 (``--peer-sizes``; with the ``bench``
extra), beside nsb_velocity in the same run: IR-SIM's ORCA step (its ``orca`` group behaviour
computing every robot's velocity, robots of radius d/2 = 0.08 m, the segment as an obstacle;
timed in blocks alternating with nsb_velocity's, so that their ratio spans the same minutes) and
the Robotarium's barrier certificate (``create_single_integrator_barrier_certificate``, its QP
through cvxopt, safety radius d, speeds within its 0.2 m/s, filtering the NSB velocity), each with
its ratio to nsb_velocity.

With ``--plot PATH``: also the scaling plot, time per robot against n for every column (``make
bench`` writes ``docs/images/scaling.png``).

With ``--neighbours``: the robot-neighbour search alone, side by side — all pairs, scipy's KD-tree
(the baseline), the compiled cell grid on one thread and on threads — which sets the thresholds
``GRID_MIN_ROBOTS`` (grid instead of all pairs) and ``_kernels.PARALLEL_MIN`` (threads).

Usage: python bench/bench_nsb_velocity.py [--sizes 5 50 500 10000 100000] [--plot PNG] [--neighbours]
                                          [--peer-sizes 5 50 200]
"""

from __future__ import annotations

import argparse
import statistics
import tempfile
import time
from collections.abc import Callable
from functools import partial
from pathlib import Path

import heap_option
import numpy as np
from scipy.spatial import cKDTree

from nsbcontrol import _kernels, formations, nsb_velocity
from nsbcontrol.obstacles import Segment
from nsbcontrol.tasks import Barycenter, ObstacleAvoidance, RigidFormation, Task

DENSE_MAX_N = 500
ORCA_MAX_N = 10_000


def orca_step(p: np.ndarray, preferred: np.ndarray, budget: float) -> float | None:
    """Median time of one RVO2 step (set every agent's position and preferred velocity, step),
    agents of radius d/2 = 0.08 m and the segment; None without pyrvo."""
    try:
        import pyrvo
    except ImportError:
        return None
    sim = pyrvo.RVOSimulator(0.2, 1.0, 10, 2.0, 2.0, 0.08, 0.3)
    for q in p:
        sim.add_agent((float(q[0]), float(q[1])))
    sim.add_obstacle([(0.45, 1.0), (0.75, 1.0)])
    sim.process_obstacles()
    rows = [(i, (float(q[0]), float(q[1])), (float(v[0]), float(v[1])))
            for i, (q, v) in enumerate(zip(p, preferred, strict=True))]

    def step() -> None:
        for i, q, v in rows:
            sim.set_agent_position(i, q)
            sim.set_agent_pref_velocity(i, v)
        sim.do_step()

    return median_time(step, budget)


def irsim_orca_step(p: np.ndarray, goal: tuple[float, float]) -> Callable[[], object] | None:
    """IR-SIM's ORCA step (its group behaviour giving every robot its velocity) for omni robots at
    ``p`` heading for ``goal`` past the segment; None without IR-SIM."""
    try:
        import irsim
        import yaml
    except ImportError:
        return None
    world = {
        "world": {"height": 10, "width": 10, "step_time": 0.2, "sample_time": 0.2,
                  "collision_mode": "unobstructed"},
        "robot": [{"number": len(p), "distribution": {"name": "manual"}, "kinematics": {"name": "omni"},
                   "shape": {"name": "circle", "radius": 0.08},
                   "state": [[float(x), float(y), 0.0] for x, y in p],
                   "goal": [goal[0], goal[1], 0.0], "group_behavior": {"name": "orca"}}],
        "obstacle": [{"shape": {"name": "linestring", "vertices": [[0.45, 1.0], [0.75, 1.0]]},
                      "state": [0.0, 0.0, 0.0]}],
    }
    with tempfile.TemporaryDirectory() as tmp:
        path = Path(tmp) / "nsb_peer.yaml"
        path.write_text(yaml.safe_dump(world))
        env = irsim.make(str(path), display=False, save_ani=False)
    # the robots' group (IR-SIM keeps its groups on the environment; the obstacle is another)
    group = next(g for g in env._object_groups if len(g) == len(p))
    step: Callable[[], object] = group.gen_group_vel
    return step


def robotarium_certificate(p: np.ndarray, preferred: np.ndarray, budget: float) -> float | None:
    """Median time of the Robotarium's single-integrator barrier certificate filtering the
    velocities ``preferred`` (n, 2) at ``p`` (its QP over every pair, cvxopt); None without it."""
    try:
        from rps.utilities.barrier_certificates import create_single_integrator_barrier_certificate
    except ImportError:
        return None
    certify = create_single_integrator_barrier_certificate(safety_radius=0.16, magnitude_limit=0.2)
    x, dxi = np.ascontiguousarray(p.T), np.ascontiguousarray(preferred.T)
    return median_time(lambda: certify(dxi, x), budget)


def peers(sizes: list[int], budget: float, rng: np.random.Generator) -> None:
    """nsb_velocity beside IR-SIM's ORCA step and the Robotarium's barrier certificate."""
    head = ("n", "nsb_velocity", "IR-SIM ORCA", "Robotarium CBF", "IR-SIM/nsb", "Robotarium/nsb")
    widths = (8, 13, 13, 15, 11, 15)
    print("\npeers, as their users run them (the bench extra):")
    print(" ".join(f"{h:>{w}}" for h, w in zip(head, widths, strict=True)))
    for n in sizes:
        p = positions(n, rng)
        stack = paper_stack(n)
        nsb = partial(nsb_velocity, stack, p)
        irsim = irsim_orca_step(p, (0.8, 1.5))
        if irsim is None:
            t_nsb, t_irsim = median_time(nsb, budget), None
        else:
            t_nsb, t_irsim = interleaved([nsb, irsim], budget)
        t_rps = robotarium_certificate(p, nsb_velocity(stack, p).reshape(-1, 2), budget)

        def ratio(t: float | None, t_nsb: float = t_nsb) -> str:
            return f"{t / t_nsb:,.0f}×" if t else "—"

        print(f"{n:>8} {fmt(t_nsb):>13} {fmt(t_irsim):>13} {fmt(t_rps):>15} {ratio(t_irsim):>11} "
              f"{ratio(t_rps):>15}", flush=True)
    if not all(_importable(m) for m in ("irsim", "rps")):
        print("(— : not installed; pip install -e '.[bench]')")


def _importable(module: str) -> bool:
    import importlib.util

    return importlib.util.find_spec(module) is not None


def paper_stack(n: int, compiled: bool = True) -> list[Task]:
    return [ObstacleAvoidance([Segment((0.45, 1.0), (0.75, 1.0))], safety_distance=0.16, gain=0.5,
                              avoid_robots=True, compiled=compiled),
            Barycenter((0.8, 1.5), gain=1.0),
            RigidFormation(formations.line(n, 0.30, np.deg2rad(-25)), gain=1.0)]


def positions(n: int, rng: np.random.Generator) -> np.ndarray:
    side = 0.25 * np.sqrt(n)          # about one robot per 0.0625 m²: neighbours within 16 cm occur
    return rng.uniform(0.0, side, (n, 2)) + [0.2, 0.2]


def median_time(fn: Callable[[], object], budget: float = 1.0, max_calls: int = 5000) -> float:
    fn()                               # warm-up (JIT compile, caches)
    samples: list[float] = []
    start = time.perf_counter()
    while len(samples) < max_calls and (time.perf_counter() - start < budget or len(samples) < 3):
        t0 = time.perf_counter()
        fn()
        samples.append(time.perf_counter() - t0)
    return statistics.median(samples)


def interleaved(fns: list[Callable[[], object]], budget: float = 1.0) -> list[float]:
    """Median time of one call of each of ``fns``, timed in alternating blocks of about 20 ms each
    (``budget`` seconds for each in all): a ratio of two of them then compares the same minutes of
    a machine whose speed drifts (on a shared virtual machine, 1.5× within a minute), which
    timing one after the other for a second each did not."""
    for fn in fns:
        fn()                            # warm-up (JIT compile, caches)
    calls = []
    for fn in fns:
        t0 = time.perf_counter()
        fn()
        calls.append(max(1, int(0.02 / max(time.perf_counter() - t0, 1e-9))))
    samples: list[list[float]] = [[] for _ in fns]
    start = time.perf_counter()
    while time.perf_counter() - start < budget * len(fns) or len(samples[0]) < 5:
        for fn, k, out in zip(fns, calls, samples, strict=True):
            t0 = time.perf_counter()
            for _ in range(k):
                fn()
            out.append((time.perf_counter() - t0) / k)
    return [statistics.median(out) for out in samples]


def fmt(seconds: float | None) -> str:
    if seconds is None:
        return "—"
    return f"{seconds * 1e6:,.1f} µs" if seconds < 1e-3 else f"{seconds * 1e3:,.2f} ms"


def neighbours(sizes: list[int], budget: float, rng: np.random.Generator) -> None:
    """The obstacle task's candidates with all pairs and on the grid; the neighbour search alone."""
    d = 0.16
    head = ("n", "cand. all pairs", "cand. on grid", "KD-tree", "grid", "grid, threads", "KD/grid",
            "1 thread/threads")
    widths = (8, 15, 14, 12, 12, 14, 9, 17)
    print(" ".join(f"{h:>{w}}" for h, w in zip(head, widths, strict=True)))
    for n in sizes:
        p = positions(n, rng)
        task = paper_stack(n)[0]
        pk = task._packed  # type: ignore[attr-defined]
        assert pk is not None

        def cands(ptr: np.ndarray, idx: np.ndarray, all_pairs: bool, p: np.ndarray = p,
                  pk: object = pk) -> object:
            return _kernels._candidates_serial(p, d, pk.shapes, pk.params, pk.edges,  # type: ignore[attr-defined]
                                               True, ptr, idx, all_pairs)

        none = np.zeros(1, dtype=np.intp)
        t_all = (median_time(partial(cands, none, none, True), budget) if n <= 20_000 else None)

        def on_grid(p: np.ndarray = p) -> object:
            ptr, idx = _kernels._neighbours_serial(p, d)
            return cands(ptr, idx, False)

        t_on_grid = median_time(on_grid, budget)

        def kd(p: np.ndarray = p) -> object:
            return cKDTree(p, balanced_tree=False).query_pairs(d, output_type="ndarray")

        t_kd = median_time(kd, budget)
        t_grid = median_time(partial(_kernels._neighbours_serial, p, d), budget)
        t_thr = median_time(partial(_kernels._neighbours_threads, p, d), budget)
        print(f"{n:>8} {fmt(t_all):>15} {fmt(t_on_grid):>14} {fmt(t_kd):>12} {fmt(t_grid):>12} "
              f"{fmt(t_thr):>14} {t_kd / t_grid:>8.1f}× {t_grid / t_thr:>16.2f}×", flush=True)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__,
                                 formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--sizes", type=int, nargs="+", default=[5, 50, 500, 10_000, 100_000])
    ap.add_argument("--budget", type=float, default=1.0, help="seconds of calls per measurement")
    ap.add_argument("--neighbours", action="store_true", help="time the neighbour searches alone")
    ap.add_argument("--peer-sizes", type=int, nargs="*", default=[5, 50, 200],
                    help="sizes of the table beside IR-SIM and the Robotarium (none: skip it)")
    ap.add_argument("--plot", type=Path, default=None,
                    help="write the scaling plot (time per robot against n, fast and numpy) here")
    heap_option.add(ap)
    args = ap.parse_args()
    heap_option.apply(args)
    rng = np.random.default_rng(2024)
    if args.neighbours:
        neighbours(args.sizes, args.budget, rng)
        return
    head = ("n", "active", "fast", "numpy", "dense", "orca", "numpy/fast", "dense/fast", "orca/fast")
    widths = (8, 7, 12, 12, 12, 12, 11, 11, 10)
    print(" ".join(f"{h:>{w}}" for h, w in zip(head, widths, strict=True)))
    rows: list[tuple[int, float, float, float | None, float | None]] = []
    for n in args.sizes:
        p = positions(n, rng)
        fast_stack, numpy_stack = paper_stack(n), paper_stack(n, compiled=False)
        active = len(fast_stack[0].candidates(p))  # type: ignore[attr-defined]
        t_fast = median_time(partial(nsb_velocity, fast_stack, p), args.budget)
        t_numpy = median_time(partial(nsb_velocity, numpy_stack, p), args.budget)
        t_dense = (median_time(partial(nsb_velocity, fast_stack, p, path="dense"), args.budget)
                   if n <= DENSE_MAX_N else None)
        t_orca = orca_step(p, nsb_velocity(fast_stack, p), args.budget) if n <= ORCA_MAX_N else None
        np.testing.assert_allclose(nsb_velocity(numpy_stack, p), nsb_velocity(fast_stack, p), atol=1e-9)
        ratio = f"{t_dense / t_fast:,.0f}×" if t_dense else "—"
        orca = f"{t_orca / t_fast:,.1f}×" if t_orca else "—"
        print(f"{n:>8} {active:>7} {fmt(t_fast):>12} {fmt(t_numpy):>12} {fmt(t_dense):>12} "
              f"{fmt(t_orca):>12} {t_numpy / t_fast:>10.1f}× {ratio:>11} {orca:>10}", flush=True)
        rows.append((n, t_fast, t_numpy, t_dense, t_orca))
    if args.plot is not None:
        scaling_plot(rows, args.plot)
        print(f"scaling plot: {args.plot}")
    if args.peer_sizes:
        peers(args.peer_sizes, args.budget, rng)


def scaling_plot(rows: list[tuple[int, float, float, float | None, float | None]], path: Path) -> None:
    """Time per robot of one call against n, log-log: the fast path, the numpy reference and (where
    measured) the dense path and one RVO2 step, all from the same run."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    n = np.array([r[0] for r in rows], dtype=float)
    fig, ax = plt.subplots(figsize=(6.4, 3.8))
    for k, label, style in ((1, "nsb_velocity (compiled, the default)", "o-"),
                            (2, "numpy reference path", "s--"), (3, "dense SVD path", "^:"),
                            (4, "RVO2 step (pyrvo, IR-SIM's ORCA)", "d-.")):
        pts = [(r[0], r[k]) for r in rows if r[k] is not None]
        if pts:
            x, y = np.array(pts, dtype=float).T
            ax.loglog(x, y / x * 1e6, style, label=label, ms=4)
    ax.set_xlabel("robots n")
    ax.set_ylabel("time per robot per call (µs)")
    ax.set_xlim(n.min() / 1.5, n.max() * 1.5)
    ax.grid(alpha=0.3, which="both")
    ax.legend(fontsize=8)
    ax.set_title("one control step of the paper's stack with robot avoidance")
    fig.tight_layout()
    path.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(path, dpi=150, metadata={"Software": None})
    plt.close(fig)


if __name__ == "__main__":
    main()

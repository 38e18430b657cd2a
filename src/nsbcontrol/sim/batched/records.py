"""The named records the batch planner hands its kernels: what a batch's runs share, fill and carry.

The top-level records (:class:`Inputs`, :class:`Outputs`, :class:`State`) are NamedTuples of
arrays. The scalar records inside them (the model, the timing, the safe law's layers, the obstacle
task per stack) are structured arrays whose fields the kernels read by name: numba's threaded
loops take a tuple's arrays, not a tuple within a tuple. :func:`packed` turns each NamedTuple
below into its structured array of one record.
"""

from __future__ import annotations

from typing import NamedTuple

import numpy as np
from numpy.typing import NDArray

from ...robots.base import KernelModel

FloatArray = NDArray[np.float64]
IntArray = NDArray[np.intp]

__all__ = ["AVOIDANCE", "BarrierRecord", "CheckRecord", "Inputs", "KernelModel", "Outputs", "State", "Timing",
           "packed"]


class Timing(NamedTuple):
    """The run's clock: the physics step (s); in physics steps the control and measurement
    periods, the command latency and the duration; the latency in s; and the team sizes from
    which the obstacle task and the safe law's pairs come from a cell grid."""

    physics_step: float
    per_control: float
    per_measure: float
    latency: float
    total: float
    latency_s: float
    grid_min: float
    pair_grid: float


class BarrierRecord(NamedTuple):
    """The safe law's layers above the fold: the trap escape on (1) or off (0), and the barrier on
    the bodies: radius and margin (m), period (s), top speed (m/s), robots avoided (1) or not."""

    escape: float
    radius: float
    margin: float
    period: float
    max_speed: float
    robots: float


class CheckRecord(NamedTuple):
    """The command check: radius and margin (m), period (s), robots checked (1) or not, samples
    of each predicted arc, on (1) or off (0)."""

    radius: float
    margin: float
    period: float
    robots: float
    samples: float
    on: float


#: Per stack (G,; a record array), the obstacle task's kernel arguments: d (m), λ_o (1/s), the speed it limits
#: to (m/s), advancing (1) or distance (0) activation, robots avoided (1) or not.
AVOIDANCE = np.dtype([("d", np.float64), ("gain", np.float64), ("speed", np.float64),
                      ("advancing", np.float64), ("robots", np.int64)])

_DTYPES: dict[type, np.dtype[np.void]] = {}


def packed(record: KernelModel | Timing | BarrierRecord | CheckRecord) -> NDArray[np.void]:
    """``record`` as a record array of one record (float fields of the same names; a record
    array, so that its fields read as attributes in Python too, as with ``NUMBA_DISABLE_JIT``)."""
    kind = type(record)
    dtype = _DTYPES.get(kind)
    if dtype is None:
        dtype = _DTYPES[kind] = np.dtype([(name, np.float64) for name in kind._fields])
    return np.array([tuple(float(x) for x in record)], dtype=dtype).view(np.recarray)


class Inputs(NamedTuple):
    """What a batch's runs share, and their draws (R runs, J steps, G stacks, L levels, n robots)."""

    start: FloatArray          # (R, n, 3) initial poses
    draws: FloatArray          # (R, D, n, 3) noise draws, in the order the single run draws them
    scale: FloatArray          # (3,) noise scale of x, y, θ
    noisy: bool
    model: NDArray[np.void]    # (1,) packed KernelModel
    units_on: bool
    timing: NDArray[np.void]   # (1,) packed Timing
    seg: IntArray              # (J,) the stack of each step
    tops: IntArray             # (G,) the levels above the fold
    codes: IntArray            # (G, L) level codes, highest first
    scal: FloatArray           # (J, L, 7) the fold's scalars per step
    offsets: FloatArray        # (G + 2 per turning step, n, 2) the formation's offsets
    off_rows: IntArray         # (J, 2) the rows of offsets the fold and the errors read
    avoid: NDArray[np.void]    # (G,) AVOIDANCE
    shapes: IntArray           # the packed obstacles (``obstacles.pack``)
    params: FloatArray
    edges: FloatArray
    verts: FloatArray          # the obstacles' vertices, obstacle k's from vptr[k]
    vptr: IntArray
    safe: NDArray[np.void]     # (1,) packed BarrierRecord
    check: NDArray[np.void]    # (1,) packed CheckRecord


class Outputs(NamedTuple):
    """What the runs fill: this call's trajectory, the log's columns, the level errors on the
    measured and the true points, and this call's active obstacle records."""

    traj: FloatArray           # (R, ticks, n, 2)
    pose: FloatArray           # (R, J, n, 3)
    measured: FloatArray       # (R, J, n, 3)
    u: FloatArray              # (R, J, n, 2)
    v: FloatArray              # (R, J, n)
    omega: FloatArray          # (R, J, n)
    wheels: FloatArray         # (R, J, n, 2)
    units: NDArray[np.int64]   # (R, J, n, 2)
    sat_v: NDArray[np.bool_]   # (R, J, n)
    sat_w: NDArray[np.bool_]   # (R, J, n)
    age: FloatArray            # (R, J, n)
    err: FloatArray            # (R, J, L)
    rerr: FloatArray           # (R, J, L, n)
    terr: FloatArray           # (R, J, L)
    trerr: FloatArray          # (R, J, L, n)
    act: IntArray              # (R, room, 5): step, robot, source, index, order
    act_dist: FloatArray       # (R, room)
    act_count: IntArray        # (R,)


class State(NamedTuple):
    """What a run carries from one kernel call to the next (per run r)."""

    true: FloatArray           # (R, n, 3) true poses
    measured: FloatArray       # (R, n, 3) the newest measurement
    running: FloatArray        # (R, n, 2) the command the robots run
    pending: FloatArray        # (R, n, 2) the command after the latency
    latch: IntArray            # (R, n, 4) the escape's latches: source, index, side, corner
    exempt: NDArray[np.bool_]  # (R, n) robots that guidance leads round the obstacles: no escape from them
    counters: NDArray[np.int64]  # (R, 4) tick, measurement tick, draws used, this call's first tick

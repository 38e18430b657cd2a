"""The control-rate log of a run: arrays in memory, one row per robot per control step in log.parquet.

One column schema (:data:`COLUMNS` and the per-task columns of :class:`LevelLog`) serves the
writer (:meth:`Log.table`) and the reader (:meth:`Log.from_table`), so they cannot drift apart.
Each task of the stack is recorded generically from the composition result: its error norm, its
error split over the robots where the task has one (:meth:`~nsbcontrol.tasks.Task.robot_errors`),
the same on the true poses for equality tasks in a simulation, and the values it asks to log.
"""

from __future__ import annotations

import io
import json
from collections.abc import Iterator
from dataclasses import dataclass, field
from pathlib import Path
from typing import TYPE_CHECKING, Any, NamedTuple

import numpy as np
from numpy.typing import NDArray

from ..compose import CompositionResult
from ..errors import NSBError
from ..files import write_atomic
from ..robots import Command
from ..tasks import Task

if TYPE_CHECKING:
    import pyarrow as pa

    from ..control.controller import MissionController

FloatArray = NDArray[np.float64]

#: Schema metadata: "true" if x, y, theta and the true_* errors hold true poses (a simulation),
#: "false" if only the measured columns exist (a live run).
TRUTH_KEY = b"nsbcontrol.truth"
#: Schema metadata: the recorded tasks (name, kind, set_based, per_robot, values) as JSON.
LEVELS_KEY = b"nsbcontrol.levels"
#: Schema metadata: the version of this column schema.
SCHEMA_KEY = b"nsbcontrol.log_schema"
LOG_SCHEMA_VERSION = "2"


def arrow_array(values: NDArray[Any], nulls: NDArray[np.bool_] | None = None) -> Any:
    """``pa.array(values, mask=nulls)`` for a 1-D numeric or boolean array, made from its buffers:
    ``pa.array`` asks pandas whether ``values`` are pandas', and importing pandas for that cost
    ``nsb run --no-report`` 0.16 s of its 1.3 s."""
    import pyarrow as pa

    v: Any = np.ascontiguousarray(values)
    missing = 0 if nulls is None else int(np.count_nonzero(nulls))
    buffers = [None if missing == 0 else _bits(~np.asarray(nulls)),      # validity: set when valid
               _bits(v) if v.dtype == np.bool_ else pa.py_buffer(v)]    # Arrow's booleans are bits
    kind = pa.bool_() if v.dtype == np.bool_ else pa.from_numpy_dtype(v.dtype)
    return pa.Array.from_buffers(kind, len(v), buffers, null_count=missing)


def numpy_column(column: Any) -> NDArray[Any]:
    """A numeric or boolean (as 0 and 1) Arrow column or array as numpy, nulls as NaN; read-only,
    a view of Arrow's buffer where it can be. Read from the buffer itself: pyarrow's ``to_numpy``
    (and ``fill_null`` with a Python value) go through its pandas shim, which imports pandas, a
    third of a second, wherever it is installed."""
    import pyarrow as pa
    import pyarrow.compute as pc

    arr = column.combine_chunks() if isinstance(column, pa.ChunkedArray) else column
    if pa.types.is_boolean(arr.type):
        arr = pc.cast(arr, pa.uint8())          # Arrow packs booleans in bits
    dtype = np.dtype(arr.type.to_pandas_dtype())     # a numpy type: pandas is not imported for it
    if not len(arr):
        return np.zeros(0, dtype=dtype)
    data: Any = arr.buffers()[1]
    out: NDArray[Any] = np.frombuffer(data, dtype=dtype, count=len(arr), offset=arr.offset * dtype.itemsize)
    if arr.null_count:
        out = np.where(numpy_column(arr.is_valid()).astype(bool), out, np.nan)
    return out


def _bits(flags: NDArray[np.bool_]) -> Any:
    """An Arrow bitmap of ``flags``: bit k of byte k // 8 is flag k."""
    import pyarrow as pa

    packed: Any = np.packbits(flags, bitorder="little")
    return pa.py_buffer(packed)


def arrow_strings(words: list[str]) -> Any:
    """``pa.array(words, pa.string())`` made from its buffers (as :func:`arrow_array`)."""
    import pyarrow as pa

    encoded = [w.encode("utf-8") for w in words]
    offsets: Any = np.zeros(len(encoded) + 1, dtype=np.int32)
    np.cumsum([len(e) for e in encoded], out=offsets[1:])
    return pa.Array.from_buffers(pa.string(), len(encoded),
                                 [None, pa.py_buffer(offsets), pa.py_buffer(b"".join(encoded))], null_count=0)


class Column(NamedTuple):
    """A column of log.parquet: its name, whether it varies per robot or only per step, its unit."""

    name: str
    per: str          # "robot" or "step"
    unit: str
    description: str


#: The fixed columns of log.parquet, in order (the per-task columns follow, then active_obstacles).
COLUMNS: tuple[Column, ...] = (
    Column("t", "step", "s", "time of the control step"),
    Column("robot", "robot", "", "robot index, from 0"),
    Column("phase", "step", "", "phase number (every event starts one)"),
    Column("x", "robot", "m", "true x (empty in a live run)"),
    Column("y", "robot", "m", "true y (empty in a live run)"),
    Column("theta", "robot", "rad", "true heading (empty in a live run)"),
    Column("x_measured", "robot", "m", "measured x, the controller's input"),
    Column("y_measured", "robot", "m", "measured y"),
    Column("theta_measured", "robot", "rad", "measured heading"),
    Column("u_x", "robot", "m/s", "NSB velocity of the controlled point, x"),
    Column("u_y", "robot", "m/s", "NSB velocity of the controlled point, y"),
    Column("v", "robot", "m/s", "commanded linear speed"),
    Column("omega", "robot", "rad/s", "commanded turn rate"),
    Column("wheel_left", "robot", "m/s", "actuator 0 (left wheel; vx for a point robot)"),
    Column("wheel_right", "robot", "m/s", "actuator 1 (right wheel; vy for a point robot)"),
    Column("wheel_left_units", "robot", "", "integer wheel command, where the robot takes one"),
    Column("wheel_right_units", "robot", "", "integer wheel command, where the robot takes one"),
    Column("saturated_v", "robot", "", "the linear speed was limited"),
    Column("saturated_omega", "robot", "", "the turn rate was limited"),
    Column("failed", "robot", "", "the robot has failed (stopped)"),
    Column("pose_age", "robot", "s", "age of the measured pose the controller used"),
    Column("estimate_error", "robot", "m", "a decentralized robot's largest error in its estimate of "
                                           "the team"),
)


def level_columns(name: str, per_robot: bool, values: list[str], truth: bool,
                  set_based: bool) -> list[Column]:
    """The columns of one recorded task called ``name`` (true errors only for an equality task of
    a run with true poses)."""
    cols = [Column(f"error.{name}", "step", "task units", f"‖σ̃‖ of {name}")]
    if per_robot:
        cols.append(Column(f"robot_error.{name}", "robot", "m", f"{name}'s error of each robot"))
    if truth and not set_based:
        cols.append(Column(f"true_error.{name}", "step", "task units", f"‖σ̃‖ of {name} on the true poses"))
        if per_robot:
            cols.append(Column(f"true_robot_error.{name}", "robot", "m",
                               f"{name}'s error of each robot on the true poses"))
    cols += [Column(f"value.{name}.{key}", "step", "", f"{key} of {name}") for key in values]
    return cols


@dataclass(frozen=True, slots=True)
class Active:
    """An active obstacle task of one robot at one step: ``source`` "obstacle" (``index`` into the
    mission's obstacles) or "robot" (``index`` of the other robot), σ_o (m), nesting order."""

    source: str
    index: int
    distance: float
    order: int


_SOURCES = ("obstacle", "robot")


class ActiveRecords:
    """A run's active obstacle tasks as columns, one record per (step, robot, active task):
    ``step``, ``robot``, ``source`` (0 "obstacle", 1 "robot"), ``index`` (into the mission's
    obstacles, or the other robot), ``distance`` σ_o (m) and nesting ``order``, sorted by (step,
    robot), each cell in the order its tasks were composed.

    ``records[j][i]`` is still the list of :class:`Active` of robot i at step j (made when read);
    the summary and the figures read the columns. The loop appends a step at a time
    (:meth:`add`); the batched simulator a kernel call's steps at a time (:meth:`add_columns`).
    """

    def __init__(self, steps: int, n: int, columns: dict[str, NDArray[Any]] | None = None) -> None:
        self.steps, self.n = steps, n
        self._parts: list[tuple[NDArray[Any], ...]] = []
        self._columns: dict[str, NDArray[Any]] | None = None
        if columns is not None:
            self.add_columns(*(columns[k] for k in self._NAMES))

    _NAMES = ("step", "robot", "source", "index", "distance", "order")
    _TYPES = (np.int64, np.int64, np.int8, np.int64, np.float64, np.int64)

    def add(self, j: int, robot: NDArray[Any], source: NDArray[Any], index: NDArray[Any],
            distance: NDArray[Any], order: NDArray[Any]) -> None:
        """Step ``j``'s records (arrays of one length), in composition order."""
        self.add_columns(np.full(len(robot), j), robot, source, index, distance, order)

    def add_columns(self, step: NDArray[Any], robot: NDArray[Any], source: NDArray[Any], index: NDArray[Any],
                    distance: NDArray[Any], order: NDArray[Any]) -> None:
        """Records of several steps at once (copied), in (step, robot) order."""
        if len(step):
            self._parts.append(tuple(np.array(c) for c in (step, robot, source, index, distance, order)))
            self._columns = None

    @property
    def columns(self) -> dict[str, NDArray[Any]]:
        """The records' columns, sorted by (step, robot), stably."""
        if self._columns is None:
            if self._parts:
                cols = [np.concatenate([part[k] for part in self._parts]).astype(t)
                        for k, t in enumerate(self._TYPES)]
            else:
                cols = [np.zeros(0, dtype=t) for t in self._TYPES]
            key = cols[0] * max(self.n, 1) + cols[1]
            if len(key) > 1 and np.any(np.diff(key) < 0):
                order = np.argsort(key, kind="stable")
                cols = [c[order] for c in cols]
            self._columns = dict(zip(self._NAMES, cols, strict=True))
            self._parts = [tuple(cols)] if len(cols[0]) else []
        return self._columns

    def __len__(self) -> int:
        return self.steps

    def _cells(self) -> NDArray[np.intp]:
        """Where each (step, robot) cell's records start in the columns ((steps · n + 1,))."""
        c = self.columns
        return np.searchsorted(c["step"] * max(self.n, 1) + c["robot"], np.arange(self.steps * self.n + 1))

    def __getitem__(self, j: int) -> list[list[Active]]:
        if not -self.steps <= j < self.steps:
            raise IndexError(j)
        j %= self.steps
        c, n = self.columns, self.n
        lo, hi = np.searchsorted(c["step"], [j, j + 1])
        row: list[list[Active]] = [[] for _ in range(n)]
        for k in range(lo, hi):
            row[int(c["robot"][k])].append(Active(_SOURCES[int(c["source"][k])], int(c["index"][k]),
                                                  float(c["distance"][k]), int(c["order"][k])))
        return row

    def __iter__(self) -> Iterator[list[list[Active]]]:
        return (self[j] for j in range(self.steps))

    def __eq__(self, other: object) -> bool:
        if not isinstance(other, ActiveRecords):
            return NotImplemented
        a, b = self.columns, other.columns
        return (self.steps, self.n) == (other.steps, other.n) and all(np.array_equal(a[k], b[k]) for k in a)

    __hash__ = None  # type: ignore[assignment]

    def rows(self, start: int, stop: int | None) -> ActiveRecords:
        """The records of steps ``start:stop``, renumbered from 0."""
        lo, hi, _ = slice(start, stop).indices(self.steps)
        c = self.columns
        keep = (c["step"] >= lo) & (c["step"] < hi)
        cols = {k: v[keep] for k, v in c.items()}
        cols["step"] = cols["step"] - lo
        return ActiveRecords(max(hi - lo, 0), self.n, cols)

    def task_times(self, period: float) -> tuple[NDArray[np.int64], NDArray[np.str_], NDArray[np.int64],
                                                 NDArray[np.float64]]:
        """How long (s) each (robot, source, index) had an active task, at ``period`` s a step, as
        columns (robot, source, index, time) ascending by (robot, source, index)."""
        c = self.columns
        span = int(c["index"].max()) + 1 if len(c["index"]) else 1
        keys, counts = np.unique((c["robot"] * 2 + c["source"]) * span + c["index"], return_counts=True)
        keys = keys.astype(np.int64)
        return (keys // span // 2, np.array(_SOURCES)[keys // span % 2], keys % span,
                counts.astype(np.float64) * period)

    def any_of(self, source: str) -> NDArray[np.bool_]:
        """(steps, n): robot i had an active task on ``source`` ("obstacle" or "robot") at step j."""
        out = np.zeros((self.steps, self.n), dtype=bool)
        c = self.columns
        mine = c["source"] == _SOURCES.index(source)
        out[c["step"][mine], c["robot"][mine]] = True
        return out

    def list_array(self) -> Any:
        """The records as log.parquet's ``active_obstacles`` column: one list per (step, robot)."""
        import pyarrow as pa

        c = self.columns
        names = arrow_strings(list(_SOURCES)).take(arrow_array(c["source"].astype(np.int64)))
        struct = pa.StructArray.from_arrays(
            [names, arrow_array(c["index"].astype(np.int32)), arrow_array(c["distance"]),
             arrow_array(c["order"].astype(np.int32))], names=["source", "index", "distance", "order"])
        offsets: Any = arrow_array(self._cells().astype(np.int32))
        return pa.ListArray.from_arrays(offsets, struct)

    @classmethod
    def from_list_array(cls, column: Any, steps: int, n: int) -> ActiveRecords:
        """The inverse of :meth:`list_array` (a log.parquet column of ``steps · n`` rows)."""
        import pyarrow as pa

        arr: Any = column.combine_chunks() if isinstance(column, pa.ChunkedArray) else column
        offsets = np.asarray(numpy_column(arr.offsets), dtype=np.int64)
        flat = arr.flatten()
        cell = np.repeat(np.arange(len(offsets) - 1), np.diff(offsets))
        words = flat.field("source").dictionary_encode()        # two words over many rows
        known = words.dictionary.to_pylist()
        robot = known.index(_SOURCES[1]) if _SOURCES[1] in known else -1
        return cls(steps, n, {
            "step": cell // max(n, 1), "robot": cell % max(n, 1),
            "source": (numpy_column(words.indices) == robot).astype(np.int8),
            "index": np.asarray(numpy_column(flat.field("index")), dtype=np.int64),
            "distance": np.asarray(numpy_column(flat.field("distance")), dtype=np.float64),
            "order": np.asarray(numpy_column(flat.field("order")), dtype=np.int64)})


@dataclass
class LevelLog:
    """One task's record, arrays [step] or [step, robot]; NaN where it does not apply (a failed
    robot, a robot with no active obstacle task, true errors of a live run)."""

    kind: str
    set_based: bool
    per_robot: bool
    error: FloatArray
    robot_error: FloatArray
    true_error: FloatArray
    true_robot_error: FloatArray
    values: dict[str, FloatArray] = field(default_factory=dict)

    def convergence_error(self, truth: bool) -> FloatArray:
        """The error the task must bring below the tolerance (J,): the largest robot error where
        the task splits over robots, else the norm; on the true poses where they exist."""
        per = self.true_robot_error if truth else self.robot_error
        if self.per_robot:
            with np.errstate(all="ignore"):
                err: FloatArray = np.nanmax(np.nan_to_num(per, nan=0.0), axis=1)
            return np.where(np.isfinite(per).any(axis=1), err, np.nan)
        return self.true_error if truth else self.error

    def rows(self, rows: slice) -> LevelLog:
        return LevelLog(self.kind, self.set_based, self.per_robot, self.error[rows], self.robot_error[rows],
                        self.true_error[rows], self.true_robot_error[rows],
                        {k: v[rows] for k, v in self.values.items()})


@dataclass
class Log:
    """Arrays indexed [control step, robot, ...] in SI units; ``levels`` holds each task's record
    by name (see :class:`LevelLog`); ``active`` the active obstacle tasks (:class:`ActiveRecords`,
    columns; ``active[j][i]`` those of robot i at step j)."""

    t: FloatArray
    pose: FloatArray
    measured: FloatArray
    u: FloatArray
    v: FloatArray
    omega: FloatArray
    wheels: FloatArray
    units: NDArray[np.int64] | None
    saturated_v: NDArray[np.bool_]
    saturated_omega: NDArray[np.bool_]
    failed: NDArray[np.bool_]
    phase: NDArray[np.int64]
    active: ActiveRecords
    levels: dict[str, LevelLog]
    truth: bool = True
    """Whether ``pose`` and the true errors hold true poses (a simulation) or stay NaN (a live run:
    only measured poses exist)."""
    age: FloatArray | None = None
    #: Decentralized missions: each robot's largest estimation error (on the true points where known).
    estimate_error: FloatArray | None = None

    @classmethod
    def empty(cls, steps: int, n: int, with_units: bool, truth: bool = True,
              levels: dict[str, LevelLog] | None = None, estimates: bool = False) -> Log:
        z = np.zeros
        return cls(z(steps), np.full((steps, n, 3), np.nan), z((steps, n, 3)), z((steps, n, 2)),
                   z((steps, n)), z((steps, n)), z((steps, n, 2)),
                   z((steps, n, 2), dtype=np.int64) if with_units else None,
                   z((steps, n), bool), z((steps, n), bool), z((steps, n), bool), z(steps, dtype=np.int64),
                   ActiveRecords(steps, n), dict(levels or {}), truth,
                   z((steps, n)), np.full((steps, n), np.nan) if estimates else None)

    @staticmethod
    def levels_for(stack: list[Task], steps: int, n: int) -> dict[str, LevelLog]:
        """Empty records of the tasks of ``stack``, by name."""
        out = {}
        for task in stack:
            per_robot = type(task).robot_errors is not Task.robot_errors   # the task splits its error
            out[task.name] = LevelLog(task.kind, task.set_based, per_robot, np.full(steps, np.nan),
                                      np.full((steps, n), np.nan), np.full(steps, np.nan),
                                      np.full((steps, n), np.nan),
                                      {k: np.full(steps, np.nan) for k in task.log_values(0.0)})
        return out

    @property
    def steps(self) -> int:
        return len(self.t)

    @property
    def n(self) -> int:
        return int(self.v.shape[1])

    def record(self, j: int, t: float, pose: FloatArray | None, measured: FloatArray, u: FloatArray,
               cmd: Command, failed: NDArray[np.bool_], result: CompositionResult | None,
               ctrl: MissionController, phase: int, true_points: FloatArray | None,
               age: FloatArray | None = None) -> None:
        self.t[j] = t
        if self.age is not None and age is not None:
            self.age[j] = age
        if pose is not None:
            self.pose[j] = pose
        self.measured[j] = measured
        self.u[j] = u
        self.v[j] = np.where(failed, 0.0, cmd.v)
        self.omega[j] = np.where(failed, 0.0, cmd.omega)
        self.wheels[j] = np.where(failed[:, None], 0.0, cmd.actuators)
        if self.units is not None and cmd.units is not None:
            self.units[j] = np.where(failed[:, None], 0, cmd.units)
        self.saturated_v[j] = cmd.saturated_v & ~failed
        self.saturated_omega[j] = cmd.saturated_omega & ~failed
        self.failed[j] = failed
        self.phase[j] = phase
        if result is None:
            return
        act = ctrl.active
        n_act = len(act)
        for lv, task in zip(result.levels, ctrl.stack(), strict=True):
            rec = self.levels.get(lv.name)
            if rec is None:
                continue
            rec.error[j] = lv.error_norm
            per = task.robot_errors(np.asarray(lv.sigma_tilde), lv.active, n_act)
            if per is not None and rec.per_robot:
                rec.robot_error[j, act] = per
            for key, value in task.log_values(t).items():
                if key in rec.values:
                    rec.values[key][j] = value
            if true_points is not None and not task.set_based:
                err = np.asarray(task.sigma_tilde(true_points[act], t))
                rec.true_error[j] = float(np.linalg.norm(err))
                true_per = task.robot_errors(err, (), n_act)
                if true_per is not None and rec.per_robot:
                    rec.true_robot_error[j, act] = true_per
            if lv.active:
                found = lv.active
                vehicle = np.fromiter((a.vehicle for a in found), np.int64, len(found))
                source = np.fromiter((a.source == "robot" for a in found), np.int8, len(found))
                index = np.fromiter((a.index for a in found), np.int64, len(found))
                index = np.where(source == 1, act[np.where(source == 1, index, 0)], index)
                self.active.add(j, act[vehicle], source, index,
                                np.fromiter((a.distance for a in found), np.float64, len(found)),
                                np.fromiter((a.order for a in found), np.int64, len(found)))

    # -- files ---------------------------------------------------------------------------------
    def table(self, start: int = 0, stop: int | None = None) -> pa.Table:
        """One row per robot per control step (columns in SI units), steps ``start:stop``."""
        import pyarrow as pa

        if start != 0 or stop is not None:
            return self.rows(start, stop).table()
        J, n = self.v.shape
        data: dict[str, Any] = {
            "t": self.t, "robot": np.arange(n, dtype=np.int32), "phase": self.phase.astype(np.int32),
            "x": self.pose[..., 0], "y": self.pose[..., 1], "theta": self.pose[..., 2],
            "x_measured": self.measured[..., 0], "y_measured": self.measured[..., 1],
            "theta_measured": self.measured[..., 2], "u_x": self.u[..., 0], "u_y": self.u[..., 1],
            "v": self.v, "omega": self.omega, "wheel_left": self.wheels[..., 0],
            "wheel_right": self.wheels[..., 1],
            "saturated_v": self.saturated_v, "saturated_omega": self.saturated_omega, "failed": self.failed,
        }
        if self.age is not None:
            data["pose_age"] = self.age
        if self.estimate_error is not None:
            data["estimate_error"] = self.estimate_error
        if self.units is not None:
            data["wheel_left_units"] = self.units[..., 0].astype(np.int32)
            data["wheel_right_units"] = self.units[..., 1].astype(np.int32)
        meta: list[dict[str, Any]] = []
        for name, lv in self.levels.items():
            data[f"error.{name}"] = lv.error
            data[f"robot_error.{name}"] = lv.robot_error
            data[f"true_error.{name}"] = lv.true_error
            data[f"true_robot_error.{name}"] = lv.true_robot_error
            data.update({f"value.{name}.{k}": v for k, v in lv.values.items()})
            meta.append({"name": name, "kind": lv.kind, "set_based": lv.set_based,
                         "per_robot": lv.per_robot, "values": list(lv.values)})
        schema = list(COLUMNS)
        for m in meta:
            schema += level_columns(m["name"], m["per_robot"], m["values"], self.truth, m["set_based"])
        arrays = {}
        for col in schema:
            if col.name not in data:
                continue
            if col.name == "robot":
                v = np.tile(data["robot"], J)
            elif col.per == "robot":
                v = np.asarray(data[col.name]).reshape(-1)
            else:
                v = np.repeat(np.asarray(data[col.name]), n)
            arrays[col.name] = arrow_array(v, np.isnan(v) if v.dtype.kind == "f" else None)
        table = pa.Table.from_arrays(list(arrays.values()), names=list(arrays))
        table = table.append_column("active_obstacles", self.active.list_array())
        return table.replace_schema_metadata({
            TRUTH_KEY: "true" if self.truth else "false", LEVELS_KEY: json.dumps(meta),
            SCHEMA_KEY: LOG_SCHEMA_VERSION})

    @classmethod
    def from_table(cls, table: pa.Table, n: int, source: str = "log") -> Log:
        """The log of a log.parquet table of ``n`` robots: the inverse of :meth:`table` (nulls
        become NaN); a table of another schema version, or not a log of ``n`` robots, is an
        NSBError naming ``source``."""
        meta = table.schema.metadata or {}
        version = meta.get(SCHEMA_KEY, b"").decode(errors="replace")
        if version != LOG_SCHEMA_VERSION:
            raise NSBError(f"{source}: log schema version {version or 'missing'!r}; this nsbcontrol "
                           f"reads version {LOG_SCHEMA_VERSION} (run the mission again)")
        need = {"t", "robot", "x", "y", "theta"}
        if not need <= set(table.column_names) or table.num_rows % max(n, 1):
            raise NSBError(f"{source}: not the log of {n} robots (columns or rows missing)")
        truth = meta.get(TRUTH_KEY, b"true") == b"true"
        J = table.num_rows // n
        names = set(table.column_names)

        def col(name: str, dtype: Any = np.float64) -> NDArray[Any]:
            return np.asarray(numpy_column(table.column(name)), dtype=dtype).reshape(J, n)

        def steps(name: str) -> FloatArray:
            return col(name)[:, 0] if J else np.zeros(0)

        units = (np.stack([col("wheel_left_units", np.int64), col("wheel_right_units", np.int64)], axis=2)
                 if "wheel_left_units" in names else None)
        levels = {}
        for m in json.loads(meta.get(LEVELS_KEY, b"[]")):
            name = m["name"]
            nan2 = np.full((J, n), np.nan)
            levels[name] = LevelLog(
                m["kind"], m["set_based"], m["per_robot"], steps(f"error.{name}"),
                col(f"robot_error.{name}") if m["per_robot"] else nan2,
                steps(f"true_error.{name}") if truth and not m["set_based"] else np.full(J, np.nan),
                col(f"true_robot_error.{name}") if truth and m["per_robot"] and not m["set_based"]
                else nan2.copy(),
                {k: steps(f"value.{name}.{k}") for k in m["values"]})
        active = ActiveRecords.from_list_array(table.column("active_obstacles"), J, n)
        return cls(steps("t"), np.stack([col("x"), col("y"), col("theta")], axis=2),
                   np.stack([col("x_measured"), col("y_measured"), col("theta_measured")], axis=2),
                   np.stack([col("u_x"), col("u_y")], axis=2), col("v"), col("omega"),
                   np.stack([col("wheel_left"), col("wheel_right")], axis=2), units,
                   col("saturated_v", bool), col("saturated_omega", bool), col("failed", bool),
                   col("phase", np.int64)[:, 0] if J else np.zeros(0, np.int64), active, levels, truth,
                   col("pose_age") if "pose_age" in names else None,
                   col("estimate_error") if "estimate_error" in names else None)

    @classmethod
    def read_table(cls, path: str | Path) -> pa.Table:
        """log.parquet's table (pyarrow's errors as they are: OSError, or ValueError for a file
        that is not Parquet). One file read as one (``pq.read_table`` imports pyarrow's dataset
        layer first, a third of a second, for a folder of files)."""
        import pyarrow.parquet as pq

        with pq.ParquetFile(path) as f:
            return f.read()

    def save(self, path: str | Path, stop: int | None = None) -> None:
        """Write steps ``:stop`` as log.parquet (zstd), atomically: a valid file at every moment."""
        import pyarrow.parquet as pq

        buf = io.BytesIO()
        pq.write_table(self.table(0, stop), buf, compression="zstd")
        write_atomic(path, buf.getvalue())

    def rows(self, start: int = 0, stop: int | None = None) -> Log:
        """The log of the steps ``start:stop`` (views: for incremental writing, or a run cut short)."""
        r = slice(start, stop)
        return Log(self.t[r], self.pose[r], self.measured[r], self.u[r], self.v[r], self.omega[r],
                   self.wheels[r], None if self.units is None else self.units[r], self.saturated_v[r],
                   self.saturated_omega[r], self.failed[r], self.phase[r], self.active.rows(start, stop),
                   {k: lv.rows(r) for k, lv in self.levels.items()}, self.truth,
                   None if self.age is None else self.age[r],
                   None if self.estimate_error is None else self.estimate_error[r])

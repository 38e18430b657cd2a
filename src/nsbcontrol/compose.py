"""Composition of a task stack into robot velocities: a registry of schemes, eq. (6) and strict priority.

A composition scheme is a function ``composer(tasks, p, t, damping, path, report) -> Composed``
registered in :data:`nsbcontrol.registry.COMPOSERS` under its name (``"nsb"``, ``"strict"``; a
plug-in adds its own through :func:`register_composer` or the ``nsbcontrol.composers`` entry point).
"""

from __future__ import annotations

import functools
import math
import numbers
import operator
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from functools import partial
from typing import Any, Literal, NamedTuple, TypeVar

import numpy as np
from numpy.typing import ArrayLike, NDArray

from . import _kernels
from . import _validate as v
from .errors import ArgumentError, CompositionError, RegistryError, TaskDefinitionError
from .linalg import Damping, as_damping, pinv, stacked_rank
from .registry import COMPOSERS, register_composer
from .tasks.base import ActiveObstacle, DenseLevel, FoldOp, LevelDetails, Task, resolved

FloatArray = NDArray[np.float64]

Composition = str
Path = Literal["fast", "dense"]
PATHS: tuple[str, ...] = ("fast", "dense")


class Row(NamedTuple):
    """One task's outcome inside a composer; vectors stacked (2n,)."""

    task: Task
    velocity: FloatArray | Callable[[], FloatArray]
    contribution: FloatArray | Callable[[], FloatArray]
    """The velocity and the contribution, or functions computing them when a report reads them."""
    sigma_tilde: FloatArray
    rank: int | Callable[[], int]
    active: tuple[ActiveObstacle, ...] = ()


class Composed(NamedTuple):
    """What a composer returns: the velocity (2n,), one :class:`Row` per task (empty unless a report
    was asked for), the active obstacle tasks and the path that was used."""

    velocity: FloatArray
    rows: list[Row]
    active: tuple[ActiveObstacle, ...]
    path: str


Composer = Callable[[list[Task], FloatArray, float, "Damping | None", str, bool], Composed]


def _readonly(a: FloatArray) -> FloatArray:
    a = np.array(a, dtype=np.float64)
    a.setflags(write=False)
    return a


class LevelReport:
    """One task of the stack after composition (arrays read-only).

    ``velocity`` (n, 2) is the task's own eq.-5 velocity v_i; ``contribution`` (n, 2) is what it
    adds to the final velocity (for eq. 6, ``N_1 ⋯ N_{i−1} v_i``; for the strict scheme, its
    increment), so the contributions sum to the composed velocity. ``rank`` is the rank of ``J_i``
    (eq. 6) or of the projected ``J_i N^A_{i−1}`` (strict). ``active`` are the active obstacle tasks
    of this level (an obstacle-avoidance task), by vehicle, closest first.

    Built from a composer's :class:`Row`; the velocity, the contribution (a product of the higher
    levels' projectors) and the rank are computed when first read, so a control loop that logs
    only the errors does not pay for them (:func:`compose` works on its own copy of the
    positions, so a caller that moves its array on still reads the report of where it was).
    """

    __slots__ = ("_contribution", "_rank", "_row", "_velocity", "active", "kind", "name", "sigma_tilde")

    def __init__(self, row: Row) -> None:
        self._row = row
        self.name: str = row.task.name
        self.kind: str = row.task.kind
        self.sigma_tilde: FloatArray = _readonly(row.sigma_tilde)
        self.active: tuple[ActiveObstacle, ...] = row.active
        self._velocity: FloatArray | None = None
        self._contribution: FloatArray | None = None
        self._rank: int | None = None

    @property
    def rank(self) -> int:
        if self._rank is None:
            self._rank = int(resolved(self._row.rank))
        return self._rank

    @property
    def velocity(self) -> FloatArray:
        if self._velocity is None:
            self._velocity = _readonly(resolved(self._row.velocity).reshape(-1, 2))
        return self._velocity

    @property
    def contribution(self) -> FloatArray:
        if self._contribution is None:
            self._contribution = _readonly(resolved(self._row.contribution).reshape(-1, 2))
        return self._contribution

    @property
    def error_norm(self) -> float:
        return float(np.linalg.norm(self.sigma_tilde))

    def __repr__(self) -> str:
        return f"LevelReport(name={self.name!r}, rank={self.rank}, error_norm={self.error_norm:.4g})"


@dataclass(frozen=True)
class CompositionResult:
    """What :func:`compose` returns: the velocities and everything that made them (read-only)."""

    velocity: FloatArray
    """Desired point velocities (n, 2), m/s."""
    levels: tuple[LevelReport, ...]
    """One report per task, highest priority first."""
    active_obstacles: tuple[ActiveObstacle, ...]
    """Every active obstacle task (vehicle, source, index, distance, nesting order), by vehicle
    and then closest first."""
    composition: str
    path: str
    t: float = 0.0
    damping: Damping | None = field(default=None)

    @property
    def ranks(self) -> tuple[int, ...]:
        return tuple(lv.rank for lv in self.levels)

    def level(self, name: str) -> LevelReport:
        """The report of the task called ``name``."""
        for lv in self.levels:
            if lv.name == name:
                return lv
        raise ArgumentError("name", f"one of {[lv.name for lv in self.levels]}", repr(name))


#: The last stack checked, the shape (n, 2) of its team's positions and the stack's :func:`_matcher`:
#: a control loop composes the same stack every step, and a task's check depends only on the number
#: of robots. The tasks are held, so their ids stay theirs.
_CHECKED: tuple[tuple[Task, ...], tuple[int, int], Callable[[Sequence[object]], bool]]


def _same(xs: Sequence[object], ys: Sequence[object]) -> bool:
    """Whether ``xs`` and ``ys`` hold the same objects in the same order (identity, not equality:
    what is kept for them is kept for those objects)."""
    return len(xs) == len(ys) and all(map(operator.is_, xs, ys))


def _matcher(ys: tuple[object, ...]) -> Callable[[Sequence[object]], bool]:
    """:func:`_same` against ``ys``, written out for the short stacks a control loop composes,
    where a generic ``all(map(operator.is_, ...))`` costs more than the test itself."""
    if len(ys) == 1:
        (a,) = ys
        return lambda xs: len(xs) == 1 and xs[0] is a
    if len(ys) == 2:
        a, b = ys
        return lambda xs: len(xs) == 2 and xs[0] is a and xs[1] is b
    if len(ys) == 3:
        a, b, c = ys
        return lambda xs: len(xs) == 3 and xs[0] is a and xs[1] is b and xs[2] is c
    if len(ys) == 4:
        a, b, c, e = ys
        return lambda xs: len(xs) == 4 and xs[0] is a and xs[1] is b and xs[2] is c and xs[3] is e
    return functools.partial(_same, ys=ys)


def _check_stack(stack: Sequence[Task], p: FloatArray) -> list[Task]:
    global _CHECKED
    if isinstance(stack, Task):
        stack = [stack]
    if not isinstance(stack, Sequence):
        raise CompositionError(f"stack: expected a list of tasks (highest priority first), got "
                               f"{type(stack).__name__}")
    tasks = list(stack)
    _, shape, same = _CHECKED
    if shape[0] == len(p) and same(tasks):
        return tasks
    if not tasks:
        raise CompositionError("stack: expected at least one task (highest priority first), got none")
    for k, task in enumerate(tasks):
        if not isinstance(task, Task):
            raise ArgumentError(f"stack[{k}]", "a Task (e.g. Barycenter, RigidFormation)",
                                v.describe(task))
        task.check(p)
    last = tuple(tasks)
    _CHECKED = (last, (len(p), 2), _matcher(last))
    return tasks


_CHECKED = ((), (0, 2), _matcher(()))


_COMPOSERS: dict[tuple[str, str], Composer] = {}


def _check_options(composition: str, path: str) -> Composer:
    found = _COMPOSERS.get((composition, path))
    if found is not None:
        return found
    try:
        composer: Composer = COMPOSERS.get(composition).build
    except RegistryError:
        raise ArgumentError("composition", f"one of {tuple(COMPOSERS.names())}", repr(composition)) from None
    if path not in PATHS:
        raise ArgumentError("path", f"one of {PATHS}", repr(path))
    _COMPOSERS[(composition, path)] = composer
    return composer


# -- eq. (6), fast ------------------------------------------------------------------------------
_T = TypeVar("_T")


def _at_level(k: int, step: Callable[[], _T]) -> _T:
    """``step()``, a task's part of the composition; a task that cannot be evaluated is named
    with its level (``stack[k]``, highest priority first)."""
    try:
        return step()
    except TaskDefinitionError as exc:
        if exc.name.startswith("stack["):
            raise
        raise TaskDefinitionError(f"stack[{k}] {exc.name}", exc.expected, exc.received) from None

def _nsb_fast(tasks: list[Task], p: FloatArray, t: float, damping: Damping | None,
              report: bool) -> tuple[FloatArray, list[Row], tuple[ActiveObstacle, ...]]:
    """Eq. (6) through each task's :meth:`~nsbcontrol.tasks.Task.level` (closed forms); without a
    report, the lowest levels that have a fold op in one compiled pass."""
    top, w = (len(tasks), np.zeros(2 * len(p))) if report else _fold(tasks, p, t, damping)
    if top == 0:
        return w, [], ()
    levels = []
    for k in reversed(range(top)):
        lvl = _at_level(k, partial(tasks[k].level, p, t, w, damping))
        w = lvl.output
        levels.append(lvl)
    if not report:
        return w, [], ()
    levels.reverse()
    rows: list[Row] = []
    higher: list[Callable[[FloatArray], FloatArray]] = []
    active: list[ActiveObstacle] = []
    for lvl in levels:
        d = lvl.details
        rows.append(Row(lvl.task, _velocity(d), _contribution(d, tuple(higher)), d.sigma_tilde,
                        _rank(d), d.active))
        higher.append(d.project)
        active.extend(d.active)
    return w, rows, tuple(active)


def _velocity(d: LevelDetails) -> Callable[[], FloatArray]:
    return lambda: d.velocity


def _rank(d: LevelDetails) -> Callable[[], int]:
    return lambda: d.rank


def _contribution(d: LevelDetails, higher: tuple[Callable[[FloatArray], FloatArray], ...]
                  ) -> Callable[[], FloatArray]:
    """``N_1 ⋯ N_{i−1} v_i``, when asked: the higher levels' projectors applied lowest first."""
    def make() -> FloatArray:
        c = d.velocity
        for proj in reversed(higher):
            c = proj(c)
        return c
    return make


_NO_AVOID: tuple[object, ...] = (1.0, 0.0, 0.0, False, np.zeros((0, 3), dtype=np.intp), np.zeros((0, 7)),
                                 np.zeros((1, 6)), False)
_NO_OFFSETS = np.zeros((0, 2))
_PAD = (0.0,) * 7
_CODES: dict[tuple[int, ...], NDArray[np.intp]] = {}


_TRUSTED: dict[tuple[type, str], bool] = {}
#: The last ops packed and their arguments: tasks hand back the same op while it holds (a fixed
#: target, no damping), and a control loop folds the same stack every step. The ops are held, so
#: their ids stay theirs.
_PACKED: tuple[tuple[FoldOp, ...], tuple[Any, ...]] = ((), ())
#: The fold kernel's compiled entry (:func:`_kernels.entry`) and packed arguments (:func:`_packed`)
#: of the checked stack (``_CHECKED``'s tuple) when all its ops are fixed.
_HOT: tuple[tuple[Task, ...] | None, Callable[..., bool], tuple[Any, ...]] = (
    None, _kernels.fold_kernel(0), ())
#: The last fold arguments packed for the kernel (:func:`_kernels.pack`): they stay while the
#: obstacle task's op does, whatever the targets do.
_KNOBS: tuple[tuple[Any, ...], tuple[Any, ...]] = ((), ())


def trusts_op(cls: type[Task], op: str = "fold_op") -> bool:
    """A class's compiled op (``fold_op``, ``escape_op``) describes its level only when the class
    defining ``level`` defines it."""
    key = (cls, op)
    trusted = _TRUSTED.get(key)
    if trusted is None:
        trusted = False
        for base in cls.__mro__:
            has_level, has_op = "level" in base.__dict__, op in base.__dict__
            if has_level or has_op:
                trusted = has_level and has_op
                break
        _TRUSTED[key] = trusted
    return trusted


def fold_args(tasks: Sequence[Task], p: FloatArray, t: float, damping: Damping | None) -> tuple[
        int, tuple[Any, ...] | None]:
    """The lowest levels that have a fold op (at most one formation and one obstacle task) as the
    fold's arguments after ``p`` (``codes, scal, offsets`` and the obstacle task's; :func:`_packed`
    packs them for :func:`~nsbcontrol._kernels.fold`): returns how many levels are left
    above them and the arguments (None when no level folds). The batched simulator packs its
    steps with it too."""
    global _PACKED
    ops: list[FoldOp] = []      # lowest level first
    kinds = 0                   # the codes folded so far, as bits
    top = len(tasks)
    while top > 0:
        task = tasks[top - 1]
        trusted = _TRUSTED.get((type(task), "fold_op"))
        if trusted is None:
            trusted = trusts_op(type(task))
        op = task.fold_op(p, t, damping) if trusted else None
        if op is None:
            break
        if op.code not in _kernels.FOLD_CODES:
            raise TaskDefinitionError(f"{task.name}.fold_op",
                                      f"a code of the compiled fold {_kernels.FOLD_CODES}", op.code)
        if op.code != _kernels.FOLD_BARYCENTER and kinds >> op.code & 1:
            break
        ops.append(op)
        kinds |= 1 << op.code
        top -= 1
    if not ops:
        return top, None
    last_ops, last_args = _PACKED
    if _same(ops, last_ops):
        return top, last_args       # the same ops as the last call (fixed targets, no damping)
    lowest_first = tuple(ops)
    ops.reverse()
    key = tuple(op.code for op in ops)
    codes = _CODES.get(key)
    if codes is None:
        codes = _CODES[key] = np.array(key, dtype=np.intp)
    flat: tuple[float, ...] = ()
    for op in ops:
        flat += op.scalars + _PAD[len(op.scalars):]
    scal = np.array(flat).reshape(len(ops), len(_PAD))
    offsets, avoid = _NO_OFFSETS, _NO_AVOID
    for op in ops:
        if op.offsets is not None:
            offsets = op.offsets
        if op.avoid is not None:
            avoid = op.avoid
    args = (codes, scal, offsets, *avoid)
    _PACKED = (lowest_first, args)
    return top, args


def _packed(args: tuple[Any, ...]) -> tuple[Any, ...]:
    """:func:`fold_args`' arguments as the compiled fold takes them: ``(scal, offsets, knobs, ints)``."""
    global _KNOBS
    codes, scal, offsets, *fixed = args
    key = (codes, *fixed)
    last, knobs = _KNOBS
    if not _same(key, last):
        knobs = _kernels.pack(*key)
        _KNOBS = (key, knobs)
    return (scal, offsets, *knobs)


def _fold(tasks: list[Task], p: FloatArray, t: float, damping: Damping | None) -> tuple[int, FloatArray]:
    """Fold the lowest levels that have a fold op in one compiled pass; returns how many levels
    are left above them and their output w (2n,)."""
    top, args = fold_args(tasks, p, t, damping)
    if args is None:
        return top, np.zeros(2 * len(p))
    w = _kernels.fold(p, *_packed(args))      # p is checked: finite, so w has its rows
    return top, w.reshape(-1)


# -- dense generic paths -----------------------------------------------------------------------
class _DenseStep(NamedTuple):
    J: FloatArray
    J_pinv: FloatArray
    v: FloatArray


def _nest_dense(subs: list[DenseLevel], w: FloatArray, damping: Damping | None) -> tuple[
        FloatArray, list[DenseLevel], list[_DenseStep]]:
    """Eq. (6) over dense levels (highest first) onto ``w``: ``w ← J⁺ rhs + (I − J⁺J) w``,
    lowest first; one-sided levels already met by ``w`` are skipped. Returns the new ``w``, the
    levels kept and their steps (highest first)."""
    kept: list[DenseLevel] = []
    steps: list[_DenseStep] = []
    for sub in reversed(subs):
        if sub.satisfied_by(w):
            continue
        P = pinv(sub.J, damping)
        v_i = P.J_pinv @ sub.rhs
        w = v_i + (w - P.exact @ (sub.J @ w))
        kept.append(sub)
        steps.append(_DenseStep(sub.J, P.exact, v_i))
    kept.reverse()
    steps.reverse()
    return w, kept, steps


def _errors(levels: list[DenseLevel]) -> FloatArray:
    """The task error of a task's kept dense levels; obstacle rows by vehicle, closest first
    (the fast path's order)."""
    if not levels:
        return np.zeros(0)
    ordered = sorted(levels, key=lambda lv: (lv.info.vehicle, lv.info.order) if lv.info else (0, 0))
    return np.concatenate([lv.sigma_tilde for lv in ordered])


def _project_dense(steps: list[_DenseStep], x: FloatArray) -> FloatArray:
    """Apply the projectors of ``steps`` (highest first) as eq. (6) nests them: ``N_1 ⋯ N_k x``."""
    for s in reversed(steps):
        x = x - s.J_pinv @ (s.J @ x)
    return x


def _nsb_dense(tasks: list[Task], p: FloatArray, t: float,
               damping: Damping | None) -> tuple[FloatArray, list[Row], tuple[ActiveObstacle, ...]]:
    """Eq. (6) with explicit SVD pseudo-inverses of every (sub-)level: the reference path."""
    w = np.zeros(2 * len(p))
    per_task: list[tuple[Task, list[DenseLevel], list[_DenseStep], FloatArray]] = []
    for k in reversed(range(len(tasks))):
        task = tasks[k]
        w_in = task.demand(p, w)
        change = w_in - w
        w, kept, steps = _nest_dense(_at_level(k, partial(task.dense_levels_on, p, t, w_in, damping)),
                                     w_in, damping)
        per_task.append((task, kept, steps, change))
    per_task.reverse()
    rows: list[Row] = []
    higher: list[_DenseStep] = []
    active: list[ActiveObstacle] = []
    for task, kept, steps, change in per_task:
        vel = np.zeros_like(w)
        for s in reversed(steps):
            vel = s.v + (vel - s.J_pinv @ (s.J @ vel))
        if change.any():     # a reshaped demand (the escape) counts as the task's own velocity
            vel = vel + _project_dense(steps, change)
        rank = stacked_rank([s.J for s in steps])
        info = _by_vehicle(tuple(k.info for k in kept if k.info is not None))
        rows.append(Row(task, vel, _project_dense(higher, vel), _errors(kept), rank, info))
        higher.extend(steps)
        active.extend(k.info for k in kept if k.info is not None)
    return w, rows, tuple(active)


def _strict_dense(tasks: list[Task], p: FloatArray, t: float,
                  damping: Damping | None) -> tuple[FloatArray, list[Row], tuple[ActiveObstacle, ...]]:
    """Strict priority with augmented-Jacobian projectors (Siciliano–Slotine):
    ``v_k = v_{k−1} + (J_k N^A_{k−1})⁺ (sigma_d_dot_k + Lambda_k sigma_tilde_k − J_k v_{k−1})``.

    One-sided (obstacle) levels are kept or dropped by the same rule as in eq. (6), applied to
    the velocity the lower tasks compose on their own with this scheme.
    """
    n2 = 2 * len(p)
    v_acc = np.zeros(n2)
    N_A = np.eye(n2)
    J_A = np.zeros((0, n2))
    rows: list[Row] = []
    active: list[ActiveObstacle] = []
    for k, task in enumerate(tasks):
        if task.set_based:   # which rows act depends on what the lower tasks compose on their own
            w_below = (_strict_dense(tasks[k + 1:], p, t, damping)[0] if k + 1 < len(tasks)
                       else np.zeros(n2))
            subs = _nest_dense(task.dense_levels_on(p, t, w_below, damping), w_below, damping)[1]
        else:
            subs = _at_level(k, partial(task.dense_levels, p, t, damping))
        start = v_acc.copy()
        rank = 0
        for sub in subs:
            P = pinv(sub.J @ N_A, damping)
            v_acc = v_acc + P.J_pinv @ (sub.rhs - sub.J @ v_acc)
            rank += P.rank
            J_A = np.vstack([J_A, sub.J])
            N_A = np.eye(n2) - pinv(J_A).exact @ J_A
        own = _nest_dense([s._replace(sense=0) for s in subs], np.zeros(n2), damping)[0]
        info = _by_vehicle(tuple(s.info for s in subs if s.info is not None))
        rows.append(Row(task, own, v_acc - start, _errors(subs), rank, info))
        active.extend(s.info for s in subs if s.info is not None)
    return v_acc, rows, tuple(active)


def _by_vehicle(active: tuple[ActiveObstacle, ...]) -> tuple[ActiveObstacle, ...]:
    return tuple(sorted(active, key=lambda a: (a.vehicle, a.order)))


@register_composer("nsb", "The paper's eq. (6): each level projected onto the null space of the level "
                          "directly above.")
def nsb_scheme(tasks: list[Task], p: FloatArray, t: float, damping: Damping | None, path: str,
               report: bool) -> Composed:
    if path == "fast":
        return Composed(*_nsb_fast(tasks, p, t, damping, report), "fast")
    w, rows, active = _nsb_dense(tasks, p, t, damping)
    return Composed(w, rows, _by_vehicle(active), "dense")


@register_composer("strict", "Strict priority with augmented-Jacobian projectors (dense, O(n³)).")
def strict_scheme(tasks: list[Task], p: FloatArray, t: float, damping: Damping | None, path: str,
                  report: bool) -> Composed:
    w, rows, active = _strict_dense(tasks, p, t, damping)
    return Composed(w, rows, _by_vehicle(active), "dense")


def _time(t: Any) -> float:
    """``t`` (s) as a float, or an ArgumentError naming it: a real number (not a string that
    reads as one), finite."""
    try:
        finite = isinstance(t, numbers.Real) and math.isfinite(t)
    except OverflowError:       # an int beyond a float
        finite = False
    if not finite:
        raise ArgumentError("t", "a finite time in s", v.describe(t))
    return float(t)


def _run(stack: Sequence[Task], positions: ArrayLike, t: float, composition: str,
         damping: Damping | float | None, path: str, report: bool) -> tuple[
             FloatArray, Composed, Damping | None]:
    p = v.positions(positions)
    tasks = _check_stack(stack, p)
    composer = _check_options(composition, path)
    damp = as_damping(damping)
    t = _time(t)
    return p, composer(tasks, p, t, damp, path, report), damp


_FLOAT64 = np.dtype(np.float64)
#: numpy's array type and allocator as module names: the control step looks them up on every call
_ndarray, _empty = np.ndarray, np.empty
#: Integer times the control step takes as floats: within ±2^53, exact (beyond, the checked path
#: converts or names them)
_INT_FLOAT = 2**53


def _control_step(stack: Sequence[Task], p: Any, t: Any) -> FloatArray | None:
    """``nsb_velocity`` without damping as a control loop calls it, in one compiled dispatch: the
    stack checked at the last call, positions a float (n, 2) C array (aligned, writeable: the
    kernel's one specialization, :func:`~nsbcontrol._validate.kernel_array`) for the same n,
    every level folded. None when any of that does not hold, or a position is not finite or beyond
    ``POSITION_LIMIT``: then the general path checks the arguments (and names what is wrong) and
    composes."""
    global _HOT
    last, shape, same = _CHECKED
    # the dtype by identity (numpy's float64 descriptor is one object; an equal one that is not
    # takes the checked path), which is cheaper than comparing it with the type on every call
    if (type(p) is not _ndarray or p.dtype is not _FLOAT64 or p.shape != shape
            or not p.flags.carray or type(stack) not in (list, tuple) or not same(stack)):
        return None
    if type(t) is not float:
        if type(t) is not int or not -_INT_FLOAT <= t <= _INT_FLOAT:
            return None
        t = float(t)
    if t - t != 0.0:        # not finite (inf - inf and nan - nan are nan): math.isfinite's call costs more
        return None
    kept, kernel, args = _HOT
    w = _empty(shape)             # not empty_like, which goes through numpy's array-function dispatch
    if kept is last:
        # the kernel's compiled entry: p is what the guard above let through, w and args ours
        return w if kernel(p, w, *args) else None
    # once per stack: the composer registered for ("nsb", "fast") stays the one first found
    if _COMPOSERS.get(("nsb", "fast")) is not nsb_scheme:
        return None
    top, folded = fold_args(last, p, t, None)
    if top or folded is None:
        return None
    args = _packed(folded)
    kernel = _kernels.fold_kernel(shape[0])
    ok = kernel(p, w, *args)
    ops, packed = _PACKED
    if packed is folded and all(op.fixed for op in ops):
        # every op fixed: this stack's while it is checked
        _HOT = (last, _kernels.entry(kernel, p, w, *args), args)
    return w if ok else None


def nsb_velocity(stack: Sequence[Task], positions: ArrayLike, t: float = 0.0,
                 composition: Composition = "nsb", damping: Damping | float | None = None,
                 path: Path = "fast") -> FloatArray:
    """Desired point velocities (n, 2) in m/s for robots at ``positions`` (n, 2) in m.

    Args:
        stack: tasks, highest priority first.
        positions: robot positions, one row [x, y] per robot, m (finite, within ±1e9 m).
        t: time, s (for time-varying targets).
        composition: ``"nsb"`` — the paper's eq. (6) for any number of levels,
            ``v = v1 + N1 (v2 + N2 (v3 + …))``, each level projected onto the null space of the level
            directly above (Chiaverini's singularity-robust scheme); ``"strict"`` — the classic
            strict-priority scheme with augmented-Jacobian projectors (dense, O(n³), for comparison).
        damping: damped least squares for the task pseudo-inverses: a fixed μ or a
            :class:`~nsbcontrol.linalg.Damping` (fixed or variable). Projectors stay exact.
        path: ``"fast"`` (closed forms, O(n + active obstacle pairs)) or ``"dense"`` (the generic
            SVD path, the reference the fast one is tested against). ``"strict"`` is always dense.
    """
    if damping is None and composition == "nsb" and path == "fast":
        hot = _control_step(stack, positions, t)
        if hot is not None:
            return hot
    w = _run(stack, positions, t, composition, damping, path, report=False)[1].velocity
    return np.asarray(w).reshape(-1, 2)


def compose(stack: Sequence[Task], positions: ArrayLike, t: float = 0.0,
            composition: Composition = "nsb", damping: Damping | float | None = None,
            path: Path = "fast") -> CompositionResult:
    """Like :func:`nsb_velocity`, returning an inspectable :class:`CompositionResult`."""
    if isinstance(positions, np.ndarray):
        positions = positions.copy()      # the report's parts are computed later, from these
    p, out, damp = _run(stack, positions, t, composition, damping, path, report=True)
    n = len(p)
    levels = tuple(LevelReport(r) for r in out.rows)
    return CompositionResult(_readonly(np.asarray(out.velocity).reshape(n, 2)), levels, out.active,
                             composition, out.path, float(t), damp)

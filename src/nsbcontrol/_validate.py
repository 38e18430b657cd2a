"""Argument checks shared by the library: each raises ArgumentError naming the argument."""

from __future__ import annotations

from typing import Any

import numpy as np
from numpy.typing import ArrayLike, NDArray

from .errors import ArgumentError

FloatArray = NDArray[np.float64]

#: The largest coordinate a position may have, m (a million km): the controller's cell grids and
#: squared distances stay far from overflow and their rounding far below their margins. Lengths,
#: gains and offsets share the bound.
POSITION_LIMIT = 1e9


def describe(value: Any) -> str:
    """A short description of a received value for error messages."""
    if isinstance(value, np.ndarray):
        if value.size <= 6:
            return f"array of shape {value.shape} {' '.join(np.array2string(value, precision=4).split())}"
        return f"array of shape {value.shape}"
    text = repr(value)
    return text if len(text) <= 80 else text[:77] + "..."


def as_float_array(value: ArrayLike, name: str, err: type[ArgumentError] = ArgumentError) -> FloatArray:
    """Convert to a float64 array, turning conversion failures into ``err``."""
    if np.iscomplexobj(value):       # np.asarray(…, float64) would drop the imaginary part
        raise err(name, "an array of real numbers", describe(value))
    try:
        arr = np.asarray(value, dtype=np.float64)
    except (TypeError, ValueError):
        raise err(name, "an array of real numbers", describe(value)) from None
    return arr


def kernel_array(value: ArrayLike, dtype: type = np.float64) -> NDArray[Any]:
    """``value`` as the compiled kernels take it: an ndarray of native ``dtype``, C-contiguous,
    aligned and writeable (copied only when it is not). numba compiles a kernel again for every
    other layout or flag it meets (a read-only, Fortran-ordered, strided or unaligned array):
    about 40 s on the first such call, and another entry in its cache."""
    if type(value) is np.ndarray and value.dtype == dtype and value.flags.carray:
        return value
    return np.require(value, dtype, ("C", "A", "W", "E"))


def finite(arr: FloatArray, name: str, err: type[ArgumentError] = ArgumentError) -> FloatArray:
    if arr.size and arr.min() >= -POSITION_LIMIT and arr.max() <= POSITION_LIMIT:
        return arr      # the usual case in two reductions (NaN fails the comparisons)
    if not np.all(np.isfinite(arr)):
        bad = np.argwhere(~np.isfinite(arr))
        where = tuple(int(i) for i in bad[0]) if arr.ndim else ()
        raise err(name, "finite values (no NaN or inf)", f"{arr[where]!r} at index {where}")
    far = np.argwhere(np.abs(arr) > POSITION_LIMIT)
    if len(far):
        where = tuple(int(i) for i in far[0]) if arr.ndim else ()
        raise err(name, f"values within ±{POSITION_LIMIT:g} (SI units: beyond, squares overflow)",
                  f"{arr[where]!r} at index {where}")
    return arr


def positions(value: ArrayLike, name: str = "positions") -> FloatArray:
    """Robot positions as a finite ``(n, 2)`` float array, n >= 1, coordinates within
    ±:data:`POSITION_LIMIT` m, as the kernels take it (:func:`kernel_array`)."""
    if (type(value) is np.ndarray and value.dtype == np.float64 and value.ndim == 2
            and value.shape[1] == 2 and value.shape[0] >= 1 and value.flags.carray
            and value.min() >= -POSITION_LIMIT and value.max() <= POSITION_LIMIT):
        return value   # the control loop's case, in two reductions (NaN fails the comparisons)
    arr = kernel_array(as_float_array(value, name))
    if arr.ndim != 2 or arr.shape[1] != 2 or arr.shape[0] < 1:
        raise ArgumentError(name, "an array of shape (n, 2) with n >= 1 (one row [x, y] per robot, m)",
                            describe(arr))
    far = np.argwhere(np.isfinite(arr) & (np.abs(arr) > POSITION_LIMIT))   # NaN and inf: finite() names them
    if len(far):
        where = tuple(int(i) for i in far[0])
        raise ArgumentError(name, f"coordinates within ±{POSITION_LIMIT:g} m",
                            f"{arr[where]!r} at index {where}")
    return finite(arr, name)


def point(value: ArrayLike, name: str, err: type[ArgumentError] = ArgumentError) -> FloatArray:
    """A finite 2-vector ``[x, y]``."""
    arr = as_float_array(value, name, err)
    if arr.shape != (2,):
        raise err(name, "a point [x, y] of shape (2,)", describe(arr))
    return finite(arr, name, err)


def positive_scalar(value: Any, name: str, err: type[ArgumentError] = ArgumentError,
                    allow_zero: bool = False) -> float:
    """A finite real scalar > 0 (>= 0 with ``allow_zero``)."""
    if isinstance(value, bool):
        raise err(name, "a real number", describe(value))
    try:
        x = float(value)
    except (TypeError, ValueError):
        raise err(name, "a real number", describe(value)) from None
    ok = (x >= 0.0) if allow_zero else (x > 0.0)
    if not np.isfinite(x) or not ok:
        raise err(name, "a finite number " + (">= 0" if allow_zero else "> 0"), describe(value))
    if x > POSITION_LIMIT:
        raise err(name, f"a number up to {POSITION_LIMIT:g} (SI units: beyond, squares overflow)",
                  describe(value))
    return x


def gain(value: ArrayLike, name: str, err: type[ArgumentError] = ArgumentError) -> float | FloatArray:
    """A positive gain: a scalar or a 1-D array of positive entries (one per task component)."""
    if isinstance(value, bool | np.bool_) or np.asarray(value).dtype == np.bool_:
        raise err(name, "a real number, not a truth value", describe(value))
    arr = as_float_array(value, name, err)
    if arr.ndim == 0:
        return positive_scalar(float(arr), name, err)
    if arr.ndim != 1 or arr.size == 0:
        raise err(name, "a positive scalar or a 1-D array of positive gains", describe(arr))
    finite(arr, name, err)
    if np.any(arr <= 0.0):
        raise err(name, "gains > 0 (Lambda must be positive definite)", describe(arr))
    arr.setflags(write=False)
    return arr

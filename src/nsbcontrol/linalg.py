"""Pseudo-inverses with a rank threshold, damped least squares and null-space projectors (dense, generic)."""

from __future__ import annotations

from dataclasses import dataclass
from functools import lru_cache

import numpy as np
from numpy.typing import NDArray

from ._validate import positive_scalar
from .errors import ArgumentError

FloatArray = NDArray[np.float64]

#: Singular values below ``RTOL * s_max`` (or below ``ATOL``) count as zero.
RTOL = 1e-10
ATOL = 1e-12


@dataclass(frozen=True)
class Damping:
    """Damped least squares for a task's pseudo-inverse: ``J# = V diag(s / (s² + μ²)) Uᵀ``.

    * fixed: ``Damping(mu=0.05)`` — a constant damping factor μ (units of J's singular values);
    * variable: ``Damping(mu=0.1, epsilon=0.05)`` — μ² = μ_max² (1 − (s_min/ε)²) while the smallest
      kept singular value s_min is below ε, and 0 otherwise (Nakamura–Hanafusa / Chiaverini), so the
      task is left undamped far from singularities.

    Singular values below the rank threshold are still truncated to zero: damping only softens the
    ones that are small but kept. The null-space projectors stay exact (``I − J⁺J`` with the
    undamped pseudo-inverse), so damping never lets a lower level disturb a higher one.
    """

    mu: float
    epsilon: float | None = None

    def __post_init__(self) -> None:
        positive_scalar(self.mu, "damping.mu", allow_zero=True)
        if self.epsilon is not None:
            positive_scalar(self.epsilon, "damping.epsilon")

    def mu2(self, s_min: float) -> float:
        """The squared damping factor for a Jacobian whose smallest kept singular value is ``s_min``."""
        if self.epsilon is None:
            return self.mu * self.mu
        if s_min >= self.epsilon:
            return 0.0
        return self.mu * self.mu * (1.0 - (s_min / self.epsilon) ** 2)

    def factor(self, s: float) -> float:
        """``s² / (s² + μ²)``: how much a damped inverse shrinks a direction of singular value ``s``.

        For tasks whose kept singular values all equal ``s`` (the paper's tasks) the damped
        pseudo-inverse is exactly this factor times the pseudo-inverse.
        """
        m2 = self.mu2(s)
        return s * s / (s * s + m2) if s > 0.0 else 0.0


def as_damping(value: Damping | float | None) -> Damping | None:
    """Accept ``None``, a fixed μ as a float, or a :class:`Damping`."""
    if value is None or isinstance(value, Damping):
        return value
    if isinstance(value, int | float) and not isinstance(value, bool):
        return Damping(mu=float(value))
    raise ArgumentError("damping", "None, a float μ >= 0 or a Damping(mu, epsilon)", repr(value))


@dataclass(frozen=True)
class PseudoInverse:
    """The result of :func:`pinv`: the (possibly damped) inverse, the exact one, rank and singular values."""

    J_pinv: FloatArray
    """The inverse used for the task velocity: damped if damping was asked for, else equal to ``exact``."""
    exact: FloatArray
    """The Moore–Penrose pseudo-inverse ``J⁺`` (rank-truncated SVD), used for projectors."""
    rank: int
    singular_values: FloatArray


def pinv(J: FloatArray, damping: Damping | None = None, rtol: float = RTOL,
         atol: float = ATOL) -> PseudoInverse:
    """SVD pseudo-inverse of ``J`` (m, l) with a rank threshold; optional damped least squares.

    Eq. (3) of the paper, ``J⁺ = Jᵀ(JJᵀ)⁻¹``, only holds for full row rank; the rigid-formation
    Jacobian has rank 2n−2 < 2n, so we never use it: the SVD form is valid for any rank.
    """
    m, cols = J.shape
    if m == 0:
        empty = np.zeros((cols, 0))
        return PseudoInverse(empty, empty, 0, np.zeros(0))
    U, s, Vt = np.linalg.svd(J, full_matrices=False)
    tol = max(atol, rtol * (float(s[0]) if s.size else 0.0))
    keep = s > tol
    rank = int(np.count_nonzero(keep))
    inv_s = np.zeros_like(s)
    inv_s[keep] = 1.0 / s[keep]
    exact = (Vt.T * inv_s) @ U.T
    if damping is None or rank == 0:
        return PseudoInverse(exact, exact, rank, s)
    mu2 = damping.mu2(float(s[keep][-1]))
    damped_s = np.zeros_like(s)
    damped_s[keep] = s[keep] / (s[keep] ** 2 + mu2)
    return PseudoInverse((Vt.T * damped_s) @ U.T, exact, rank, s)


def null_space_projector(J: FloatArray, rtol: float = RTOL, atol: float = ATOL) -> FloatArray:
    """The orthogonal projector ``N = I − J⁺J`` onto the null space of ``J`` (l, l)."""
    P = pinv(J, rtol=rtol, atol=atol).exact
    return np.eye(J.shape[1]) - P @ J


@lru_cache(maxsize=16)
def _mean_weights(n: int) -> FloatArray:
    w = np.full(n, 1.0 / n)
    w.setflags(write=False)
    return w


def mean_rows(a: FloatArray) -> FloatArray:
    """Mean of the rows of an (n, k) array, e.g. the barycenter of positions (n, 2).

    A matrix–vector product: numpy's ``a.mean(axis=0)`` on a tall, narrow array is ~20x slower.
    """
    out: FloatArray = _mean_weights(len(a)) @ a
    return out


def stacked_rank(rows: list[FloatArray]) -> int:
    """Rank of the Jacobians ``rows`` stacked (each (m_k, 2n)), with the pseudo-inverse's threshold:
    the true rank of a level made of several rows (three obstacles around one robot: 2, not 3)."""
    if not rows:
        return 0
    return pinv(np.vstack(rows)).rank

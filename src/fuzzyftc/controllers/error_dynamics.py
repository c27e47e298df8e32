"""The tracking-error dynamics that the fuzzy controllers and computed torque design with, eqs. (26)-(27).

For subsystem ``i`` of order ``n`` with error vector ``e_i = [e, e', ..., e^(n-1)]`` (5)-(7),
eq. (26) reads ``e' = A e + B (...)`` with the companion matrix ``A`` whose last row is ``-K``,
``K = [k_n, ..., k_1]``, so that ``det(sI - A) = s^n + k_1 s^(n-1) + ... + k_n``, and
``B = [0 ... 0 1]^T``. ``P`` solves the Lyapunov equation ``A^T P + P A = -Q`` (27); the
sliding variable of the adaptive laws is ``s = e^T P B``, for which only the last column of ``P``
is needed.
"""

from __future__ import annotations

import functools
import math

import numba
import numpy as np
from scipy import linalg

#: default n-fold pole of the error dynamics, ``K`` = the coefficients of ``(s + DEFAULT_POLE)^n``
#: (chosen for the paper presets by the A2 study, docs/reproduction.md)
DEFAULT_POLE = 0.75


def companion_matrix(K) -> np.ndarray:
    """``A`` of the error dynamics (26): ones on the superdiagonal, last row ``-K``.

    ``K = [k_n, ..., k_1]``, so that ``det(sI - A) = s^n + k_1 s^(n-1) + ... + k_n``.
    """
    K = np.atleast_1d(np.asarray(K, dtype=float))
    n = K.size
    A = np.zeros((n, n))
    A[np.arange(n - 1), np.arange(1, n)] = 1.0
    A[-1, :] = -K
    return A


def lyapunov_matrix(K, Q) -> np.ndarray:
    """``P`` with ``A^T P + P A = -Q`` (27) for ``A = companion_matrix(K)``.

    Raises
    ------
    ValueError
        If ``A`` is not Hurwitz or ``Q`` is not symmetric positive definite; the message gives
        the eigenvalues.
    """
    Q = np.asarray(Q, dtype=float)
    K = np.atleast_1d(np.asarray(K, dtype=float))
    return _lyapunov_matrix(tuple(K.tolist()), Q.shape, tuple(Q.ravel().tolist())).copy()


@functools.lru_cache(maxsize=256)
def _lyapunov_matrix(K: tuple, q_shape: tuple, q_values: tuple) -> np.ndarray:
    # pure in (K, Q); validating and compiling a scenario solve it several times, and a campaign
    # validates thousands of scenarios with the same gains (a third of a validation, measured)
    A = companion_matrix(K)
    n = A.shape[0]
    Q = np.asarray(q_values, dtype=float).reshape(q_shape)
    if Q.ndim == 0:
        Q = float(Q) * np.eye(n)
    if Q.shape != (n, n):
        raise ValueError(f"Q must be a number or a {n}x{n} matrix, got shape {Q.shape}")
    check_hurwitz(K)
    if not np.allclose(Q, Q.T, rtol=1e-12, atol=1e-12):
        raise ValueError(f"Q = {Q.tolist()} is not symmetric")
    q_eigs = np.linalg.eigvalsh(Q)
    if not np.all(q_eigs > 0):
        raise ValueError(f"Q = {Q.tolist()} is not positive definite (eigenvalues {np.round(q_eigs, 6).tolist()})")
    # solve_continuous_lyapunov(a, q) solves a X + X a^H = q; with a = A^T this is (27).
    P = linalg.solve_continuous_lyapunov(A.T, -Q)
    return 0.5 * (P + P.T)


def check_hurwitz(K) -> None:
    """Raise ``ValueError`` (with the poles) unless ``companion_matrix(K)`` is Hurwitz."""
    poles = np.linalg.eigvals(companion_matrix(K))
    if not np.all(poles.real < 0):
        raise ValueError(
            f"K = {np.asarray(K).tolist()} is not Hurwitz: the error dynamics have poles "
            f"{np.round(poles, 4).tolist()} (all real parts must be < 0)"
        )


def default_gain(order: int, pole: float = DEFAULT_POLE) -> list[float]:
    """``K = [k_n, ..., k_1]``: the coefficients of ``(s + pole)^n``, an n-fold pole at ``-pole``."""
    return np.poly(np.full(order, -pole))[:0:-1].tolist()


def gains_per_subsystem(K, orders) -> list[list[float]]:
    """``K`` of every subsystem: ``None`` (the default poles), one list for all, or one per subsystem."""
    if K is None:
        return [default_gain(n) for n in orders]
    if K and isinstance(K[0], (list, tuple)):
        return [list(k) for k in K]
    return [list(K)] * len(orders)


def q_per_subsystem(Q, q: int) -> list:
    """``Q`` per subsystem. A number or a matrix (a list of lists of numbers) serves every
    subsystem; a list of numbers, or a list mixing numbers and matrices, gives one per subsystem."""
    if not isinstance(Q, list):
        return [Q] * q
    if all(isinstance(row, list) and all(not isinstance(v, list) for v in row) for row in Q):
        return [Q] * q  # one matrix
    if len(Q) != q:
        raise ValueError(f"controller.Q = {Q!r}: a list of Q's needs one per subsystem ({q})")
    return Q


def resolve_gains(K, orders, key: str = "controller.K") -> list[list[float]]:
    """Validate ``K`` against the subsystem orders (finite numbers, right length, Hurwitz)."""
    Ks = gains_per_subsystem(K, orders)
    if len(Ks) != len(orders):
        raise ValueError(f"{key}: {len(Ks)} rows for {len(orders)} subsystems")
    for i, (k, n) in enumerate(zip(Ks, orders)):
        if any(isinstance(v, bool) or not isinstance(v, (int, float)) or not math.isfinite(v) for v in k):
            raise ValueError(f"{key} = {K!r}: expected finite numbers")
        if len(k) != n:
            raise ValueError(f"{key} = {K!r}: subsystem {i + 1} has order {n}, so K needs {n} entries [k{n}, ..., k1]")
        try:
            check_hurwitz(k)
        except ValueError as exc:
            raise ValueError(f"{key}: {exc}") from None
    return [[float(v) for v in k] for k in Ks]


def resolve_lyapunov(K, Q, orders, key: str = "controller") -> None:
    """Validate ``Q`` (symmetric positive definite, per subsystem) for the gains ``K``."""
    Ks = gains_per_subsystem(K, orders)
    try:
        Qs = q_per_subsystem(Q, len(orders))
    except ValueError as exc:
        raise ValueError(str(exc)) from None
    for k, q_i in zip(Ks, Qs):
        if isinstance(q_i, list):
            arr = np.asarray(q_i, dtype=float) if all(isinstance(r, list) for r in q_i) else None
            if arr is None or arr.ndim != 2 or not np.all(np.isfinite(arr)):
                raise ValueError(f"{key}.Q = {Q!r}: expected a square matrix of finite numbers")
        elif isinstance(q_i, bool) or not isinstance(q_i, (int, float)) or not math.isfinite(q_i):
            raise ValueError(f"{key}.Q = {Q!r}: expected a number or a matrix of finite numbers")
        try:
            lyapunov_matrix(k, q_i)
        except ValueError as exc:
            raise ValueError(f"{key}.Q: {exc}") from None


def sliding_gains(K, Q, orders) -> np.ndarray:
    """``P_i B_i`` (the last column of ``P_i``, eq. 27) of every subsystem, padded to ``(q, n_max)``."""
    Ks = gains_per_subsystem(K, orders)
    Qs = q_per_subsystem(Q, len(orders))
    out = np.zeros((len(orders), max(orders)))
    for i, (k, q_i, n) in enumerate(zip(Ks, Qs, orders)):
        key = tuple(map(tuple, q_i)) if isinstance(q_i, list) else float(q_i)
        out[i, :n] = _cached_p_last(tuple(k), key)
    return out


def padded_gains(K, orders) -> np.ndarray:
    """``K`` of every subsystem padded to ``(q, n_max)``."""
    out = np.zeros((len(orders), max(orders)))
    for i, (k, n) in enumerate(zip(gains_per_subsystem(K, orders), orders)):
        out[i, :n] = k
    return out


_P_CACHE: dict = {}


def _cached_p_last(K: tuple, Q) -> np.ndarray:
    """``P B`` of eq. (27) for one subsystem (``Q`` a number or a tuple of rows); memoised, as
    batches solve the same few Lyapunov equations thousands of times."""
    key = (K, Q)
    if key not in _P_CACHE:
        P = lyapunov_matrix(list(K), np.asarray(Q, dtype=float))
        _P_CACHE[key] = P[:, -1].copy()
    return _P_CACHE[key]


@numba.njit(cache=True, inline="always")
def sliding_variable(error, p_last, i, order):
    """``s_i = e_i^T P_i B_i`` (15)-(17): ``P_i B_i`` is the last column of ``P_i`` (row ``i`` of ``p_last``)."""
    s = 0.0
    for j in range(order):
        s += error[j] * p_last[i, j]
    return s

"""The direct adaptive fuzzy fault-tolerant tracking controller (DAFFTTC), eqs. (13)-(18), (26)-(27).

Per subsystem ``i`` with tracking error vector ``e_i = [e, e', ..., e^(n-1)]`` (5)-(7)::

    s_i      = e_i^T P_i B_i                                    (sliding variable of 15-17)
    u_i      = w_i^T theta_i + u_ri                             (14)
    u_ri     = sign(s_i) eps_hat_i - sigma_i^2                  (15)
    theta_i' = gamma s_i w_i                                    (16)
    eps_hat' = eta |s_i|                                        (17)
    sigma_i' = -delta0 sigma_i                                  (18)

``P_i`` solves ``A_i^T P_i + P_i A_i = -Q_i`` (27) for the companion matrix ``A_i`` of the
error dynamics (26), whose last row is ``-K_i``. Because ``B_i = [0 ... 0 1]^T``, only the last
column of ``P_i`` enters the law: the engine is given ``p_i = P_i B_i`` and never ``K`` itself.

The robust term is faithful by default (``sign``); ``sat`` and ``tanh`` replace ``sign(s)`` by
``sat(s / phi)`` or ``tanh(s / phi)`` with a boundary width ``phi``, the usual remedy for the
chattering a discontinuous law produces at a finite step.
"""

from __future__ import annotations

import math

import numba
import numpy as np
from scipy import linalg

ROBUST_TERMS = ("sign", "sat", "tanh")
SIGN, SAT, TANH = range(3)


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
    A = companion_matrix(K)
    n = A.shape[0]
    Q = np.asarray(Q, dtype=float)
    if Q.ndim == 0:
        Q = float(Q) * np.eye(n)
    if Q.shape != (n, n):
        raise ValueError(f"Q must be a number or a {n}x{n} matrix, got shape {Q.shape}")
    poles = np.linalg.eigvals(A)
    if not np.all(poles.real < 0):
        raise ValueError(
            f"K = {np.asarray(K).tolist()} is not Hurwitz: the error dynamics have poles "
            f"{np.round(poles, 4).tolist()} (all real parts must be < 0)"
        )
    if not np.allclose(Q, Q.T, rtol=1e-12, atol=1e-12):
        raise ValueError(f"Q = {Q.tolist()} is not symmetric")
    q_eigs = np.linalg.eigvalsh(Q)
    if not np.all(q_eigs > 0):
        raise ValueError(f"Q = {Q.tolist()} is not positive definite (eigenvalues {np.round(q_eigs, 6).tolist()})")
    # solve_continuous_lyapunov(a, q) solves a X + X a^H = q; with a = A^T this is (27).
    P = linalg.solve_continuous_lyapunov(A.T, -Q)
    return 0.5 * (P + P.T)


@numba.njit(cache=True, inline="always")
def sliding_variable(error, p_last, i, order):
    """``s_i = e_i^T P_i B_i`` (15)-(17): ``P_i B_i`` is the last column of ``P_i`` (row ``i`` of ``p_last``)."""
    s = 0.0
    for j in range(order):
        s += error[j] * p_last[i, j]
    return s


@numba.njit(cache=True, inline="always")
def switching_function(s, kind, width):
    """``sign(s)`` of (15), or its smooth replacement ``sat(s/width)`` / ``tanh(s/width)``."""
    if kind == SIGN:
        if s > 0.0:
            return 1.0
        if s < 0.0:
            return -1.0
        return 0.0
    if kind == SAT:
        return min(1.0, max(-1.0, s / width))
    return math.tanh(s / width)


@numba.njit(cache=True, inline="always")
def robust_term(s, eps_hat, sigma, kind, width):
    """``u_r = sign(s) eps_hat - sigma^2`` (15)."""
    return switching_function(s, kind, width) * eps_hat - sigma * sigma

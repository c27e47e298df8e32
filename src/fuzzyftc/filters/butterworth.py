"""Butterworth low-pass filter ``u_fi = H_L(s) u_i`` (Fig. 1, Table 2, eq. 40).

    H_L(s) = a_0 / (s^n + a_(n-1) s^(n-1) + ... + a_1 s + a_0)                 (Fig. 1)

with the Butterworth denominator for order ``n`` and cutoff ``omega_c``; for ``n = 2`` and
``omega_c = 1 rad/s`` this is eq. (40), ``1 / (s^2 + 1.414 s + 1)``. The denominator is the
polynomial whose roots are the Butterworth poles ``omega_c exp(i pi (2k + n - 1) / (2n))``,
``k = 1..n``, on the left half of the circle of radius ``omega_c``; the tests check it against
Table 2 and against ``scipy.signal.butter(n, omega_c, analog=True)``.

The filter runs inside the closed loop as a state-space block in controllable companion form,
its states being the filtered control and its derivatives, ``z = [u_f, u_f', ..., u_f^(n-1)]``::

    z_j' = z_(j+1)                                     (j < n)
    z_n' = a_0 u - a_0 z_1 - a_1 z_2 - ... - a_(n-1) z_n
    u_f  = z_1

so the filtered control is itself a state, integrated with the plant by the same RK4 step.
"""

from __future__ import annotations

from dataclasses import dataclass

import numba
import numpy as np

ORDERS = (1, 2, 3, 4, 5)  # Table 2 gives orders 2-5; order 1 is 1/(s/omega_c + 1)


@numba.njit(cache=True, inline="always")
def filter_rates(stage, Zs, us, q, filter_offset, filter_den, dZ):
    """Rates of the ``q`` filters ``u_fi = H_L(s) u_i`` (Fig. 1) in companion form, fed ``us`` (q,).

    The states of filter ``i`` are ``Zs[filter_offset + i n_f + j]``, ``j < n_f``; their rates go to
    ``dZ[stage, ...]`` at the same places. One definition for the compiled loop and the exported C
    step (:mod:`fuzzyftc.export`).
    """
    nf = filter_den.shape[0]
    for i in range(q):
        base = filter_offset + i * nf
        acc = filter_den[0] * us[i]
        for j in range(nf):
            acc -= filter_den[j] * Zs[base + j]
        for j in range(nf - 1):
            dZ[stage, base + j] = Zs[base + j + 1]
        dZ[stage, base + nf - 1] = acc


@dataclass(frozen=True)
class ButterworthFilter:
    """Analog Butterworth low-pass of ``order`` 1-5 and cutoff ``cutoff`` (rad/s)."""

    order: int = 2
    cutoff: float = 1.0

    def __post_init__(self):
        if self.order not in ORDERS:
            raise ValueError(f"filter order must be one of {ORDERS}, got {self.order}")
        if not (self.cutoff > 0 and np.isfinite(self.cutoff)):
            raise ValueError(f"filter cutoff must be finite and > 0 rad/s, got {self.cutoff}")

    def poles(self) -> np.ndarray:
        """The ``n`` Butterworth poles ``omega_c exp(i pi (2k + n - 1) / (2n))``, ``k = 1..n``."""
        n = self.order
        k = np.arange(1, n + 1)
        return self.cutoff * np.exp(1j * np.pi * (2 * k + n - 1) / (2 * n))

    def transfer_function(self) -> tuple[np.ndarray, np.ndarray]:
        """``(num, den)`` of ``H_L(s)``, highest power first, ``den[0] = 1`` and ``num = a_0``."""
        den = np.poly(self.poles()).real  # the poles come in conjugate pairs: real coefficients
        return np.array([den[-1]]), den

    def denominator(self) -> np.ndarray:
        """``[a_0, a_1, ..., a_(n-1)]``: the denominator's coefficients, lowest power first."""
        _, den = self.transfer_function()
        return den[::-1][:-1].copy()

    def state_space(self) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
        """``(A, B, C, D)`` of the companion form used in the loop."""
        n = self.order
        a = self.denominator()
        A = np.zeros((n, n))
        A[np.arange(n - 1), np.arange(1, n)] = 1.0
        A[-1, :] = -a
        B = np.zeros((n, 1))
        B[-1, 0] = a[0]
        C = np.zeros((1, n))
        C[0, 0] = 1.0
        return A, B, C, np.zeros((1, 1))

    def frequency_response(self, omega) -> np.ndarray:
        """``H_L(j omega)`` at the angular frequencies ``omega`` (rad/s)."""
        from scipy import signal

        num, den = self.transfer_function()
        _, h = signal.freqs(num, den, worN=np.atleast_1d(np.asarray(omega, dtype=float)))
        return h

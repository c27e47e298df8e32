"""Reference trajectories ``y_di(t)`` with analytic derivatives (eq. 39, Assumption 3).

The paper tracks ``y_d = [sin t, sin t]`` (39). Every output gets one signal of the form

    sine:      y_d(t) = offset + amplitude sin(frequency t + phase)
    constant:  y_d(t) = offset

whose k-th derivative is ``amplitude frequency^k sin(frequency t + phase + k pi/2)`` (and 0 for
a constant): the error vector ``[e, e', ..., e^(n-1)]`` (5)-(7) needs them exactly.
"""

from __future__ import annotations

import math

import numba
import numpy as np

KINDS = ("sine", "constant")
SINE, CONSTANT = range(2)
# columns of the packed (q, 5) reference array
KIND, AMPLITUDE, FREQUENCY, PHASE, OFFSET = range(5)


@numba.njit(cache=True)
def reference_derivative(signal, t, order):
    """``d^order y_d / dt^order`` at ``t`` for one packed signal row."""
    if order == 0:
        value = signal[OFFSET]
    else:
        value = 0.0
    if signal[KIND] == SINE:
        w = signal[FREQUENCY]
        value += signal[AMPLITUDE] * w ** order * math.sin(w * t + signal[PHASE] + order * 0.5 * math.pi)
    return value


def reference_values(signals: np.ndarray, t: np.ndarray, order: int = 0) -> np.ndarray:
    """``(len(t), q)`` values of the ``order``-th derivative of every reference signal."""
    t = np.asarray(t, dtype=float)
    out = np.empty((t.size, signals.shape[0]))
    for i, row in enumerate(signals):
        base = row[OFFSET] if order == 0 else 0.0
        if row[KIND] == SINE:
            w = row[FREQUENCY]
            out[:, i] = base + row[AMPLITUDE] * w**order * np.sin(w * t + row[PHASE] + order * 0.5 * np.pi)
        else:
            out[:, i] = base
    return out

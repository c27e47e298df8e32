"""Reference trajectories ``y_di(t)`` with analytic derivatives (eq. 39, Assumption 3).

The paper tracks ``y_d = [sin t, sin t]`` (39). Every output gets one signal of the form

    sine:      y_d(t) = offset + amplitude sin(frequency t + phase)
    constant:  y_d(t) = offset

whose k-th derivative is ``amplitude frequency^k sin(frequency t + phase + k pi/2)`` (and 0 for
a constant): the error vector ``[e, e', ..., e^(n-1)]`` (5)-(7) needs them exactly.
"""

from __future__ import annotations

import math
from typing import Literal, get_args

import numba
import numpy as np

Kind = Literal["sine", "constant"]
KINDS = get_args(Kind)
SINE, CONSTANT = range(2)
# columns of the packed (q, 5) reference array
KIND, AMPLITUDE, FREQUENCY, PHASE, OFFSET = range(5)


def pack_references(reference, q: int) -> np.ndarray:
    """The ``(q, 5)`` array the loop takes, from a validated ``[reference]`` section."""

    def per_output(value):
        return list(value) if isinstance(value, list) else [value] * q

    return np.column_stack(
        [
            [KINDS.index(k) for k in per_output(reference.kind)],
            per_output(reference.amplitude),
            per_output(reference.frequency),
            per_output(reference.phase),
            per_output(reference.offset),
        ]
    ).astype(np.float64)


@numba.njit(cache=True, inline="always")
def reference_derivatives(signals, i, t, count, out):
    """``out[i, j] = d^j y_di / dt^j`` at ``t`` for ``j < count`` (one sine and one cosine)."""
    w = signals[i, FREQUENCY]
    angle = w * t + signals[i, PHASE]
    sine = signals[i, AMPLITUDE] * math.sin(angle) if signals[i, KIND] == SINE else 0.0
    cosine = signals[i, AMPLITUDE] * math.cos(angle) if signals[i, KIND] == SINE else 0.0
    scale = 1.0
    for j in range(count):
        phase = j % 4  # derivatives of sin cycle: sin, cos, -sin, -cos
        base = sine if phase % 2 == 0 else cosine
        out[i, j] = scale * (base if phase < 2 else -base)
        scale *= w
    out[i, 0] += signals[i, OFFSET]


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

"""Switching functions of the robust terms: the discontinuous ``sign`` and its boundary-layer
replacements (Slotine and Li, *Applied Nonlinear Control*, 1991, Sec. 7.2).

``sign(s)`` is what eq. (15) prints; at a finite step it chatters. ``sat(s / width)`` and
``tanh(s / width)`` are continuous inside a boundary layer of the given width, the usual remedy.
"""

from __future__ import annotations

import math
from typing import Literal, get_args

import numba

Switching = Literal["sign", "sat", "tanh"]
SWITCHING = get_args(Switching)
SIGN, SAT, TANH = range(3)


@numba.njit(cache=True, inline="always")
def switching_function(s, kind, width):
    """``sign(s)``, or its smooth replacement ``sat(s/width)`` / ``tanh(s/width)``."""
    if kind == SIGN:
        if s > 0.0:
            return 1.0
        if s < 0.0:
            return -1.0
        return 0.0
    if kind == SAT:
        return min(1.0, max(-1.0, s / width))
    return math.tanh(s / width)

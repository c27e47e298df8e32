"""Sensor faults on measured states (ambiguity A10: the paper names them but never specifies them).

The controller sees ``z_j`` instead of the true state ``x_j``. With measurement noise ``v_j``
(held over a sample period) and the faults active on state ``j`` applied in the order given::

    bias   z_j <- z_j + value
    drift  z_j <- z_j + value (t - start)
    gain   z_j <- value z_j
    noise  z_j <- z_j + value n_k           (n_k standard normal, drawn per sample period)
    stuck  z_j <- z_j at the first sample t_k >= start (latched)

each for ``start <= t < end``.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Literal, NamedTuple, get_args

import numpy as np

Kind = Literal["bias", "drift", "gain", "noise", "stuck"]
KINDS = get_args(Kind)
BIAS, DRIFT, GAIN, NOISE, STUCK = range(5)


@dataclass(frozen=True)
class SensorFault:
    """One sensor fault on state index ``target`` (see the module docstring for ``value``)."""

    kind: str
    target: int
    start: float
    end: float = math.inf
    value: float = 0.0


class SensorFaults(NamedTuple):
    """The sensor faults of a run as the compiled loop takes them."""

    target: np.ndarray  # (F,) int: state index
    kind: np.ndarray  # (F,) int: BIAS ... STUCK
    start: np.ndarray  # (F,)
    end: np.ndarray  # (F,)
    value: np.ndarray  # (F,)
    unit_noise: np.ndarray  # (steps + 1, F) standard normal draws for NOISE faults, or (1, F) zeros


def pack_sensor_faults(faults: list[SensorFault], unit_noise: np.ndarray) -> SensorFaults:
    return SensorFaults(
        target=np.array([f.target for f in faults], np.int64),
        kind=np.array([KINDS.index(f.kind) for f in faults], np.int64),
        start=np.array([f.start for f in faults], np.float64),
        end=np.array([f.end for f in faults], np.float64),
        value=np.array([f.value for f in faults], np.float64),
        unit_noise=unit_noise,
    )

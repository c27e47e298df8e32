"""``smc``: model-free sliding-mode control with a boundary layer (Slotine and Li, *Applied
Nonlinear Control*, 1991, Secs. 7.1-7.2, with no model-based equivalent control).

Per subsystem ``i`` of order ``n``, with the error vector ``e_i = [e, e', ..., e^(n-1)]`` (5)-(7)::

    s_i = (d/dt + lambda)^(n-1) e = sum_j C(n-1, j) lambda^(n-1-j) e^(j)       (sliding surface)
    u_i = k_s s_i + k sat(s_i / phi)

``lambda = pole``, ``k = gain``, ``phi = boundary_width``, ``k_s = proportional``; ``switching``
chooses ``sat`` (default), ``tanh`` or the discontinuous ``sign``. On ``s = 0`` the error decays
as ``(s + lambda)^(n-1)``; inside the boundary layer the law is linear, so the error settles in a
band of width about ``phi / lambda^(n-1)`` instead of chattering. It needs no model: ``k`` must
only dominate what the plant, faults and disturbance add to ``y^(n)``, scaled by the input gain.
Logged: ``s``.
"""

from __future__ import annotations

from math import comb
from typing import Literal, NamedTuple

import numpy as np
from pydantic import Field

from ..config_types import NonNegative, Positive
from .base import Controller, ControllerConfig, tracking_error
from .switching import SWITCHING, Switching, switching_function


class SmcConfig(ControllerConfig):
    """``[controller] kind = "smc"``."""

    kind: Literal["smc"] = "smc"
    pole: Positive = Field(2.0, description="lambda of the surface s = (d/dt + lambda)^(n-1) e [1/s]")
    gain: Positive = Field(30.0, description="switching gain k")
    boundary_width: Positive = Field(0.2, description="boundary-layer width phi")
    proportional: NonNegative = Field(10.0, description="linear gain k_s on s")
    switching: Switching = Field("sat", description="switching function: sat, tanh or the discontinuous sign")


class SmcData(NamedTuple):
    orders: np.ndarray  # (q,) int
    offsets: np.ndarray  # (q,) int
    surface: np.ndarray  # (q, n_max): coefficients of s in e, e', ...
    gain: float
    boundary_width: float
    proportional: float
    switching: int
    error: np.ndarray  # (n_max,) work
    sliding: np.ndarray  # (q,) s at the sample, for the log


class Smc(Controller):
    kind = "smc"
    description = "model-free sliding-mode control on s = (d/dt + lambda)^(n-1) e with a boundary layer"
    Config = SmcConfig
    Data = SmcData
    signals = ("s",)

    def pack(self, config, scenario, plant):
        surface = np.zeros((plant.q, max(plant.orders)))
        for i, n in enumerate(plant.orders):
            for j in range(n):
                surface[i, j] = comb(n - 1, j) * config.pole ** (n - 1 - j)
        return SmcData(
            orders=np.asarray(plant.orders, np.int64),
            offsets=np.asarray(plant.offsets, np.int64),
            surface=surface,
            gain=float(config.gain),
            boundary_width=float(config.boundary_width),
            proportional=float(config.proportional),
            switching=SWITCHING.index(config.switching),
            error=np.zeros(max(plant.orders)),
            sliding=np.zeros(plant.q),
        )

    @staticmethod
    def output(data, stage, h, t, z, uf, yd, states, rates, u, plant):
        for i in range(data.orders.shape[0]):
            n = data.orders[i]
            tracking_error(z, yd, data.offsets, i, n, data.error)  # (5)-(7)
            s = 0.0
            for j in range(n):
                s += data.surface[i, j] * data.error[j]
            u[i] = data.proportional * s + data.gain * switching_function(s, data.switching, data.boundary_width)
            if stage == 0:
                data.sliding[i] = s

    @staticmethod
    def log(data, states, out):
        for i in range(data.orders.shape[0]):
            out[0, i] = data.sliding[i]

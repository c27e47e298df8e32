"""``pid``: a PID controller per subsystem on the tracking error, with a filtered derivative and
anti-windup (Astrom and Hagglund, *Advanced PID Control*, 2006, Secs. 3.3 and 3.5).

Per subsystem ``i``, with ``e = y_di - y_i`` (5) from the measured output::

    u_i  = kp e + I + D                          (the command, before the actuator limit)
    D    = kd N (e - w),     w' = N (e - w)      (derivative = "filtered": e' through a first-order
                                                  filter of bandwidth N, the output alone measured)
    D    = kd (y_di' - z_i2)                      (derivative = "measured": the measured velocity,
                                                  the state the other controllers read too)
    I'   = ki e + (sat(u_i) - u_i) / T_t         (anti_windup = "back-calculation", the default)
    I'   = 0 while saturated and ki e drives u further out, else ki e     ("clamping")
    I'   = ki e                                  ("none")

With ``derivative = "measured"`` the filter state still runs (unused), so that the state layout
does not depend on the option; it needs subsystems of order 2 or more (a measured ``e'``).

``sat`` is the scenario's actuator limit (``[actuator] limit``; without one the anti-windup
never acts). ``D`` is ``kd e'`` low-passed at ``N`` rad/s: ``D(s) = kd s / (1 + s/N) e(s)``; its
filter starts at ``w(0) = e(0)`` so that the first sample has no derivative kick. The tracking
time ``T_t`` defaults to ``sqrt(Ti Td) = sqrt(kd / ki)`` (``Ti = kp/ki``, ``Td = kd/kp``), or
``Ti`` when ``kd = 0``.

States integrated by the loop: ``integral`` (I, q), ``derivative_filter`` (w, q). Logged:
``integral`` and ``derivative`` (the terms I and D).
"""

from __future__ import annotations

import math
from typing import Literal, NamedTuple, get_args

import numpy as np
from pydantic import Field, model_validator

from ..config_types import Positive, RealOrList
from .base import Controller, ControllerConfig, StateBlock, per_subsystem

AntiWindup = Literal["back-calculation", "clamping", "none"]
ANTI_WINDUP = get_args(AntiWindup)
BACK_CALCULATION, CLAMPING, NO_ANTI_WINDUP = range(3)
Derivative = Literal["filtered", "measured"]
DERIVATIVES = get_args(Derivative)
FILTERED, MEASURED = range(2)


class PidConfig(ControllerConfig):
    """``[controller] kind = "pid"``: gains (a number, or one per subsystem), derivative filter
    bandwidth ``derivative_filter`` (rad/s), anti-windup and its tracking time (s)."""

    kind: Literal["pid"] = "pid"
    kp: RealOrList = Field(100.0, description="proportional gain (a number, or one per subsystem), >= 0")
    ki: RealOrList = Field(50.0, description="integral gain, >= 0")
    kd: RealOrList = Field(20.0, description="derivative gain, >= 0")
    derivative: Derivative = Field(
        "filtered",
        description="the derivative term's e': filtered from the output, or measured (the velocity state, order >= 2)",
    )
    derivative_filter: Positive = Field(50.0, description="bandwidth N of the derivative's first-order filter [rad/s]")
    anti_windup: AntiWindup = Field(
        "back-calculation", description="what the integrator does while the actuator limit saturates the command"
    )
    tracking_time: Positive | None = Field(
        None, description="back-calculation time constant T_t [s]; none: sqrt(kd/ki)"
    )

    @model_validator(mode="after")
    def _non_negative_gains(self):
        for key in ("kp", "ki", "kd"):
            value = getattr(self, key)
            if any(v < 0 for v in (value if isinstance(value, list) else [value])):
                raise ValueError(f"{key} = {value}: PID gains must be >= 0")
        return self


class PidData(NamedTuple):
    offsets: np.ndarray  # (q,) int
    derivative_source: int  # FILTERED or MEASURED
    kp: np.ndarray  # (q,)
    ki: np.ndarray
    kd: np.ndarray
    bandwidth: float  # N
    anti_windup: int
    tracking_rate: np.ndarray  # (q,) 1 / T_t
    limit: np.ndarray  # (q,) the actuator limit, inf for none
    derivative: np.ndarray  # (q,) D at the sample, for the log


def _tracking_time(kp, ki, kd, configured):
    if configured is not None:
        return configured
    if ki > 0 and kd > 0:
        return math.sqrt(kd / ki)
    if ki > 0:
        return kp / ki if kp > 0 else 1.0
    return 1.0  # no integrator: the anti-windup term never acts


class Pid(Controller):
    kind = "pid"
    description = "PID per subsystem on the tracking error, filtered derivative, anti-windup"
    Config = PidConfig
    Data = PidData
    signals = ("integral", "derivative")

    def resolve(self, config, plant):
        for key in ("kp", "ki", "kd"):
            value = getattr(config, key)
            if isinstance(value, list) and len(value) != plant.q:
                raise ValueError(f"controller.{key} = {value}: give one number or {plant.q} (one per subsystem)")
        if config.derivative == "measured" and min(plant.orders) < 2:
            raise ValueError(
                f"controller.derivative = 'measured': {plant.name} has a subsystem of order 1, whose velocity is "
                "not a state; use 'filtered'"
            )
        return config

    def states(self, config, plant):
        return (StateBlock("integral", plant.q), StateBlock("derivative_filter", plant.q))

    def initial_states(self, config, scenario, plant):
        from ..references import pack_references, reference_values

        x0 = scenario.initial_state()
        yd0 = reference_values(pack_references(scenario.reference, plant.q), np.zeros(1))[0]
        e0 = yd0 - x0[list(plant.offsets)]  # the derivative filter starts at e(0): no kick
        return np.concatenate([np.zeros(plant.q), e0])

    def pack(self, config, scenario, plant):
        q = plant.q
        kp, ki, kd = (per_subsystem(getattr(config, key), q) for key in ("kp", "ki", "kd"))
        rate = [1.0 / _tracking_time(p, i, d, config.tracking_time) for p, i, d in zip(kp, ki, kd)]
        return PidData(
            offsets=np.asarray(plant.offsets, np.int64),
            derivative_source=DERIVATIVES.index(config.derivative),
            kp=kp,
            ki=ki,
            kd=kd,
            bandwidth=float(config.derivative_filter),
            anti_windup=ANTI_WINDUP.index(config.anti_windup),
            tracking_rate=np.asarray(rate),
            limit=scenario.actuator_limits(q),
            derivative=np.zeros(q),
        )

    @staticmethod
    def output(data, stage, h, t, z, uf, yd, states, rates, u, plant):
        q = data.offsets.shape[0]
        for i in range(q):
            e = yd[i, 0] - z[data.offsets[i]]  # e_i = y_di - y_i, eq. (5)
            integral = states[i]
            filtered = states[q + i]
            if data.derivative_source == MEASURED:
                derivative = data.kd[i] * (yd[i, 1] - z[data.offsets[i] + 1])  # e' from the measured velocity
            else:
                derivative = data.kd[i] * data.bandwidth * (e - filtered)
            command = data.kp[i] * e + integral + derivative
            u[i] = command
            limited = min(max(command, -data.limit[i]), data.limit[i])
            rate = data.ki[i] * e
            if data.anti_windup == BACK_CALCULATION:
                rate += (limited - command) * data.tracking_rate[i]
            elif data.anti_windup == CLAMPING and limited != command and rate * command > 0.0:
                rate = 0.0
            rates[i] = rate
            rates[q + i] = data.bandwidth * (e - filtered)
            if stage == 0:
                data.derivative[i] = derivative

    @staticmethod
    def log(data, states, out):
        for i in range(data.offsets.shape[0]):
            out[0, i] = states[i]
            out[1, i] = data.derivative[i]

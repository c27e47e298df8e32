"""``computed-torque``: feedback linearisation with the nominal plant model (Slotine and Li,
*Applied Nonlinear Control*, 1991, Sec. 6.1; for manipulators, Spong, Hutchinson and Vidyasagar,
*Robot Modeling and Control*, 2006, Sec. 8.3).

It knows the plant's ``f`` (with the scenario's parameters, or ``model_params`` to study model
error), not the faults and not the disturbance. Per subsystem ``i`` of order ``n``, with
``e_i = [e, e', ..., e^(n-1)]`` (5)-(7) and ``K = [k_n, ..., k_1]`` as in eq. (26)::

    v_i = y_di^(n) + k_1 e^(n-1) + ... + k_n e          (the desired highest derivative)
    solve f_i(x, u_i) = v_i for u_i                       (eq. 8 with the model's f)

so that, with the true plant, no fault and no disturbance, ``e^(n) + k_1 e^(n-1) + ... + k_n e = 0``.
Because ``f_i`` may be nonaffine in ``u_i`` (eq. 2), the inversion is numerical: Newton's method
with a finite-difference slope (step ``step max(1, |u_i|)``), from the previous command, at most
``iterations`` iterations, stopping when ``|f_i - v_i| <= tolerance max(1, |v_i|)``, the iterate
kept in ``[-u_bound, u_bound]``. The form (1) makes ``f_i`` depend on ``u_i`` alone, so one
perturbed evaluation of the plant gives every subsystem's slope at once. For a plant affine in
``u`` the first step is exact to the slope's rounding.

Logged: ``v`` and the inversion's final ``residual`` ``|f_i(x, u_i) - v_i|`` (large where ``v_i``
is out of the actuator's reach).
"""

from __future__ import annotations

import math
from typing import Any, Literal, NamedTuple

import numba
import numpy as np
from pydantic import Field

from ..config_types import Positive
from .base import Controller, ControllerConfig, tracking_error
from .error_dynamics import padded_gains, resolve_gains

DEFAULT_POLE = 2.0


class ComputedTorqueConfig(ControllerConfig):
    """``[controller] kind = "computed-torque"``: ``K`` of the error dynamics (default: an n-fold
    pole at -2), the nominal model's parameters and the inversion's settings."""

    kind: Literal["computed-torque"] = "computed-torque"
    K: list[Any] | None = Field(None, description="error dynamics [k_n, ..., k_1], Hurwitz; none: an n-fold pole at -2")
    model_params: dict[str, Any] = Field(
        default_factory=dict, description="the nominal model's plant parameters where they differ from the plant's"
    )
    iterations: int = Field(20, ge=1, le=1000, description="Newton iterations at most per inversion")
    tolerance: Positive = Field(1e-10, description="stop when |f_i - v_i| <= tolerance max(1, |v_i|)")
    step: Positive = Field(1e-6, description="relative finite-difference step of the slope df_i/du_i")
    u_bound: Positive = Field(1e6, description="the inversion keeps u_i within [-u_bound, u_bound]")


class ComputedTorqueData(NamedTuple):
    orders: np.ndarray  # (q,) int
    offsets: np.ndarray  # (q,) int
    gains: np.ndarray  # (q, n_max): K
    model_params: np.ndarray  # the nominal model's packed parameters
    iterations: int
    tolerance: float
    step: float
    u_bound: float
    error: np.ndarray  # (n_max,) work
    target: np.ndarray  # (q,) v
    command: np.ndarray  # (q,) the iterate; its last value starts the next inversion
    perturbed: np.ndarray  # (q,)
    f0: np.ndarray  # (q,)
    f1: np.ndarray  # (q,)
    residual: np.ndarray  # (q,)
    logged: np.ndarray  # (2, q): v and residual at the sample


class ComputedTorque(Controller):
    kind = "computed-torque"
    description = "feedback linearisation with the nominal model, f_i(x, u_i) = v_i solved by Newton"
    Config = ComputedTorqueConfig
    Data = ComputedTorqueData
    signals = ("v", "residual")

    def resolve(self, config, plant):
        if config.K is None:
            from .error_dynamics import default_gain

            K = [default_gain(n, DEFAULT_POLE) for n in plant.orders]
        else:
            K = resolve_gains(config.K, plant.orders)
        for key, value in config.model_params.items():
            if key not in plant.defaults:
                raise ValueError(
                    f"controller.model_params.{key}: unknown parameter of {plant.name}; "
                    f"allowed: {', '.join(plant.defaults)}"
                )
            if key in plant.choices and value not in plant.choices[key]:
                raise ValueError(f"controller.model_params.{key} = {value!r}: allowed: {', '.join(plant.choices[key])}")
            if key not in plant.choices and (
                isinstance(value, bool) or not isinstance(value, (int, float)) or not math.isfinite(value)
            ):
                raise ValueError(f"controller.model_params.{key} = {value!r}: expected a finite number")
        try:
            plant.check_params(config.model_params)
        except ValueError as exc:
            raise ValueError(str(exc).replace("plant.params.", "controller.model_params.")) from None
        return config.model_copy(update={"K": K[0] if len(set(plant.orders)) == 1 else K})

    def pack(self, config, scenario, plant):
        q = plant.q
        params = plant.pack_params({**scenario.plant.params, **config.model_params})
        return ComputedTorqueData(
            orders=np.asarray(plant.orders, np.int64),
            offsets=np.asarray(plant.offsets, np.int64),
            gains=padded_gains(config.K, plant.orders),
            model_params=params,
            iterations=int(config.iterations),
            tolerance=float(config.tolerance),
            step=float(config.step),
            u_bound=float(config.u_bound),
            error=np.zeros(max(plant.orders)),
            target=np.zeros(q),
            command=np.zeros(q),
            perturbed=np.zeros(q),
            f0=np.zeros(q),
            f1=np.zeros(q),
            residual=np.zeros(q),
            logged=np.zeros((2, q)),
        )

    @staticmethod
    def output(data, stage, h, t, z, uf, yd, states, rates, u, plant):
        q = data.orders.shape[0]
        for i in range(q):
            n = data.orders[i]
            tracking_error(z, yd, data.offsets, i, n, data.error)  # (5)-(7)
            v = yd[i, n]
            for j in range(n):
                v += data.gains[i, j] * data.error[j]  # y_d^(n) + k_1 e^(n-1) + ... + k_n e
            data.target[i] = v
        invert_model(data, t, z, plant)
        for i in range(q):
            u[i] = data.command[i]
            if stage == 0:
                data.logged[0, i] = data.target[i]
                data.logged[1, i] = data.residual[i]

    @staticmethod
    def log(data, states, out):
        for i in range(data.orders.shape[0]):
            out[0, i] = data.logged[0, i]
            out[1, i] = data.logged[1, i]


@numba.njit(cache=True, inline="always")
def invert_model(data, t, z, plant):
    """Newton's method on ``f_i(t, z, u_i) = v_i`` for every subsystem at once (see the module
    docstring); leaves the solution in ``data.command`` and ``|f_i - v_i|`` in ``data.residual``."""
    q = data.orders.shape[0]
    for iteration in range(data.iterations + 1):
        for i in range(q):  # a model that fails leaves NaN: the command turns non-finite, the run stops
            data.f0[i] = math.nan
            data.f1[i] = math.nan
        plant.dynamics(t, z, data.command, data.model_params, data.f0)
        converged = True
        for i in range(q):
            r = data.f0[i] - data.target[i]
            data.residual[i] = abs(r)
            if not (abs(r) <= data.tolerance * max(1.0, abs(data.target[i]))):
                converged = False
        if converged or iteration == data.iterations:
            return
        for i in range(q):
            data.perturbed[i] = data.command[i] + data.step * max(1.0, abs(data.command[i]))
        plant.dynamics(t, z, data.perturbed, data.model_params, data.f1)
        for i in range(q):
            du = data.perturbed[i] - data.command[i]
            slope = (data.f1[i] - data.f0[i]) / du
            if slope != 0.0 and math.isfinite(slope):
                candidate = data.command[i] - (data.f0[i] - data.target[i]) / slope
                data.command[i] = min(max(candidate, -data.u_bound), data.u_bound)

"""``adaptive-fuzzy``: the paper's fuzzy approximator without its fault-tolerant terms.

Per subsystem ``i``, with ``s_i = e_i^T P_i B_i`` as in DAFFTTC (eqs. 26-27)::

    u_i      = w_i^T theta_i                                    (14) without u_ri
    theta_i' = gamma s_i w_i                                    (16)

no robust term, no ``eps_hat``, no ``sigma``: the "without FTC" controller that fault-tolerant
control papers compare against (a direct adaptive fuzzy controller in the sense of Wang, *Adaptive
Fuzzy Systems and Control*, 1994). The approximator and its robust options (leakage, projection,
dead zone) are :mod:`fuzzyftc.fuzzy.adaptive`, the same code DAFFTTC runs. Logged: ``s``,
``theta_norm``.
"""

from __future__ import annotations

from typing import Any, ClassVar, Literal, NamedTuple

import numpy as np
from pydantic import Field, model_validator

from ..config_types import NonNegative, Positive, Real
from ..fuzzy.adaptive import (
    LEAKAGES,
    FuzzyApproximator,
    Leakage,
    approximator_advance,
    approximator_output,
    pack_approximator,
    theta_norm,
)
from .base import Controller, ControllerConfig, tracking_error
from .error_dynamics import resolve_gains, resolve_lyapunov, sliding_gains, sliding_variable


class AdaptiveFuzzyConfig(ControllerConfig):
    """``[controller] kind = "adaptive-fuzzy"``: ``K``, ``Q`` of the sliding variable (26)-(27),
    the adaptation gain and the robust options of :mod:`fuzzyftc.fuzzy.adaptive`."""

    kind: Literal["adaptive-fuzzy"] = "adaptive-fuzzy"
    K: list[Any] | None = Field(
        None,
        description="error dynamics [k_n, ..., k_1] of eq. (26), Hurwitz; a list per "
        "subsystem, or none for an n-fold pole at -0.75 (the A2 study)",
    )
    Q: Any = Field(
        10.0,
        description="Lyapunov Q of eq. (27): a number q for q I, a matrix, or one per subsystem; "
        "symmetric positive definite",
    )
    gamma: Positive = Field(2.0, description="adaptation gain of theta, eq. (16) (Table 3)")
    theta0: Real = Field(0.0, description="initial rule conclusions theta(0) (Table 3)")
    leakage: Leakage = Field(
        "none",
        description="robust modification of the adaptive laws: sigma- or e-modification (Ioannou and Sun, ch. 8)",
    )
    leakage_gain: NonNegative = Field(0.0, description="sigma of the sigma-modification or nu of the e-modification")
    theta_radius: Positive | None = Field(None, description="projection of each theta onto the ball of this radius")
    dead_zone: NonNegative = Field(0.0, description="no adaptation while |s| is below this")

    @model_validator(mode="after")
    def _leakage(self):
        if self.leakage != "none" and self.leakage_gain <= 0:
            raise ValueError(f"leakage = {self.leakage!r} needs leakage_gain > 0")
        if self.leakage == "none" and self.leakage_gain > 0:
            raise ValueError(
                f"leakage_gain = {self.leakage_gain} has no effect with leakage = 'none' "
                f"(allowed leakages: {', '.join(LEAKAGES)})"
            )
        return self


class AdaptiveFuzzyData(NamedTuple):
    approximator: FuzzyApproximator
    p_last: np.ndarray  # (q, n_max): P_i B_i, eq. (27)
    orders: np.ndarray  # (q,) int
    offsets: np.ndarray  # (q,) int
    error: np.ndarray  # (n_max,) work
    sliding: np.ndarray  # (q,) s at the sample, for the log


def pack_fuzzy_law(config, scenario, plant) -> tuple[FuzzyApproximator, np.ndarray]:
    """The approximator and ``P_i B_i`` of a fuzzy controller's resolved section."""
    approximator = pack_approximator(
        scenario.fuzzy,
        plant,
        config.gamma,
        config.theta0,
        config.leakage,
        config.leakage_gain,
        config.theta_radius,
        config.dead_zone,
    )
    return approximator, sliding_gains(config.K, config.Q, plant.orders)


class AdaptiveFuzzy(Controller):
    kind = "adaptive-fuzzy"
    description = "the same fuzzy approximator without fault-tolerant terms: u = w^T theta, theta' = gamma s w"
    Config = AdaptiveFuzzyConfig
    Data: ClassVar[type] = AdaptiveFuzzyData
    signals: ClassVar[tuple[str, ...]] = ("s", "theta_norm")
    uses_fuzzy = True

    def resolve(self, config, plant):
        K = resolve_gains(config.K, plant.orders)
        resolve_lyapunov(K, config.Q, plant.orders)
        return config.model_copy(update={"K": K[0] if len(set(plant.orders)) == 1 else K})

    def pack(self, config, scenario, plant):
        approximator, p_last = pack_fuzzy_law(config, scenario, plant)
        return AdaptiveFuzzyData(
            approximator=approximator,
            p_last=p_last,
            orders=np.asarray(plant.orders, np.int64),
            offsets=np.asarray(plant.offsets, np.int64),
            error=np.zeros(max(plant.orders)),
            sliding=np.zeros(plant.q),
        )

    @staticmethod
    def output(data, stage, h, t, z, uf, yd, states, rates, u, plant):
        for i in range(data.orders.shape[0]):
            n = data.orders[i]
            tracking_error(z, yd, data.offsets, i, n, data.error)  # (5)-(7)
            s = sliding_variable(data.error, data.p_last, i, n)
            u[i] = approximator_output(data.approximator, i, stage, h, z, uf, s)  # u = w^T theta
            if stage == 0:
                data.sliding[i] = s

    @staticmethod
    def advance(data, weights, states):
        approximator_advance(data.approximator, weights)  # theta by eq. (16)

    @staticmethod
    def log(data, states, out):
        for i in range(data.orders.shape[0]):
            out[0, i] = data.sliding[i]
            out[1, i] = theta_norm(data.approximator, i)

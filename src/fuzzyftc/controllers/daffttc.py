"""``daffttc``: the direct adaptive fuzzy fault-tolerant tracking controller, eqs. (13)-(18), (26)-(27).

Per subsystem ``i`` with tracking error vector ``e_i = [e, e', ..., e^(n-1)]`` (5)-(7)::

    s_i      = e_i^T P_i B_i                                    (sliding variable of 15-17)
    u_i      = w_i^T theta_i + u_ri                             (14)
    u_ri     = sign(s_i) eps_hat_i - sigma_i^2                  (15)
    theta_i' = gamma s_i w_i                                    (16)
    eps_hat' = eta |s_i|                                        (17)
    sigma_i' = -delta0 sigma_i                                  (18)

``P_i`` solves ``A_i^T P_i + P_i A_i = -Q_i`` (27) for the companion matrix ``A_i`` of the error
dynamics (26), whose last row is ``-K_i`` (:mod:`fuzzyftc.controllers.error_dynamics`). The
approximator ``w_i^T theta_i`` and the law (16), with its robust options, are
:mod:`fuzzyftc.fuzzy.adaptive`, shared with ``adaptive-fuzzy``.

Options, off by default (the paper's law as printed):

- ``robust_term = "sat" | "tanh"`` replaces ``sign(s)`` in (15) by ``sat(s / phi)`` or
  ``tanh(s / phi)`` of width ``phi = boundary_width``, the usual remedy for the chattering a
  discontinuous law produces at a finite step;
- ``leakage = "sigma" | "e"``, ``leakage_gain``: sigma- or e-modification of (16) and (17)
  (Ioannou and Sun, *Robust Adaptive Control*, 1996, ch. 8; Narendra and Annaswamy 1987):
  ``eps_hat' = eta |s| - leakage_gain eps_hat`` or ``eta |s| (1 - leakage_gain eps_hat)``;
- ``theta_radius``: projection of ``theta_i`` onto the ball of that radius;
- ``eps_hat_max``: projection of ``eps_hat_i`` onto ``[0, eps_hat_max]`` (its rate is zero at the
  bound, and the state is clipped after every step);
- ``dead_zone``: no adaptation of ``theta`` or ``eps_hat`` while ``|s_i| < dead_zone``.

These are what a practitioner adds when ``eps_hat`` drifts upward, as (17) makes it do under any
persistent error: its rate is never negative.

States integrated by the loop: ``eps_hat`` (q), ``sigma`` (q); ``theta`` is advanced by the
approximator itself. Logged: ``s``, ``eps_hat``, ``sigma``, ``theta_norm``.
"""

from __future__ import annotations

from typing import Literal, NamedTuple

import numba
import numpy as np
from pydantic import Field, model_validator

from ..config_types import NonNegative, Positive, Real
from ..fuzzy.adaptive import (
    E_MODIFICATION,
    LEAKAGES,
    SIGMA_MODIFICATION,
    FuzzyApproximator,
    approximator_advance,
    approximator_output,
    theta_norm,
)
from .adaptive_fuzzy import AdaptiveFuzzy, AdaptiveFuzzyConfig, pack_fuzzy_law
from .base import StateBlock, finite_or_inf, tracking_error
from .error_dynamics import sliding_variable
from .switching import SWITCHING, Switching, switching_function


class DaffttcConfig(AdaptiveFuzzyConfig):
    """``[controller] kind = "daffttc"``: gains of Table 3 (A2, A3) and the robust options.

    ``K = [k_n, ..., k_1]``: the last row of the error-dynamics matrix ``A`` (26) is ``-K``
    (for n = 2, ``[k2, k1]``); a list of lists gives one per subsystem. By default every
    subsystem gets the poles the A2 study chose for the paper presets, an n-fold pole at
    ``-0.75``: the coefficients of ``(s + 0.75)^n``. ``Q`` is a number ``q`` meaning ``q I``, a
    matrix, or a list of either, one per subsystem.
    """

    kind: Literal["daffttc"] = "daffttc"  # type: ignore[assignment]  # each kind names itself
    eta: Positive = Field(1.5, description="adaptation gain of eps_hat, eq. (17) (Table 3, A3)")
    delta0: Positive = Field(1.5, description="decay rate of sigma, eq. (18) (Table 3, A3)")
    eps_hat0: NonNegative = Field(0.0, description="initial eps_hat (Table 3)")
    sigma0: Real = Field(1.5, description="initial sigma (Table 3)")
    robust_term: Switching = Field(
        "sign",
        description="switching function of the robust term (15): the paper's sign, or sat/tanh with a boundary layer",
    )
    # see docs/reproduction.md: 0.05 still chatters at dt = 0.01
    boundary_width: Positive = Field(2.0, description="boundary-layer width phi of sat/tanh")
    eps_hat_max: Positive | None = Field(None, description="projection of eps_hat onto [0, eps_hat_max]")

    @model_validator(mode="after")
    def _eps_hat_bound(self):
        if self.eps_hat_max is not None and self.eps_hat_max < self.eps_hat0:
            raise ValueError(f"eps_hat_max = {self.eps_hat_max} is below eps_hat0 = {self.eps_hat0}")
        return self


class DaffttcData(NamedTuple):
    approximator: FuzzyApproximator
    p_last: np.ndarray  # (q, n_max): P_i B_i, eq. (27)
    orders: np.ndarray  # (q,) int
    offsets: np.ndarray  # (q,) int
    eta: np.ndarray  # (q,) gain of (17)
    delta0: np.ndarray  # (q,) rate of (18)
    robust_kind: int  # SIGN, SAT, TANH
    boundary_width: float
    leakage: int
    leakage_gain: float
    eps_hat_max: float  # inf: no projection
    dead_zone: float
    error: np.ndarray  # (n_max,) work: the error vector of one subsystem
    sliding: np.ndarray  # (q,) s at the sample, for the log


class Daffttc(AdaptiveFuzzy):
    kind = "daffttc"
    description = "the paper's direct adaptive fuzzy fault-tolerant tracking controller, eqs. (13)-(18)"
    Config = DaffttcConfig
    Data = DaffttcData
    signals = ("s", "eps_hat", "sigma", "theta_norm")
    final_metrics = ("eps_hat",)

    def states(self, config, plant):
        return (StateBlock("eps_hat", plant.q), StateBlock("sigma", plant.q))

    def initial_states(self, config, scenario, plant):
        return np.concatenate([np.full(plant.q, config.eps_hat0), np.full(plant.q, config.sigma0)])

    def pack(self, config, scenario, plant):
        approximator, p_last = pack_fuzzy_law(config, scenario, plant)
        q = plant.q
        return DaffttcData(
            approximator=approximator,
            p_last=p_last,
            orders=np.asarray(plant.orders, np.int64),
            offsets=np.asarray(plant.offsets, np.int64),
            eta=np.full(q, config.eta),
            delta0=np.full(q, config.delta0),
            robust_kind=SWITCHING.index(config.robust_term),
            boundary_width=float(config.boundary_width),
            leakage=LEAKAGES.index(config.leakage),
            leakage_gain=float(config.leakage_gain),
            eps_hat_max=finite_or_inf(config.eps_hat_max),
            dead_zone=float(config.dead_zone),
            error=np.zeros(max(plant.orders)),
            sliding=np.zeros(q),
        )

    @staticmethod
    def output(data, stage, h, t, z, uf, yd, states, rates, u, plant):
        q = data.orders.shape[0]
        for i in range(q):
            n = data.orders[i]
            tracking_error(z, yd, data.offsets, i, n, data.error)  # (5)-(7)
            s = sliding_variable(data.error, data.p_last, i, n)  # s = e^T P B
            fuzzy_output = approximator_output(data.approximator, i, stage, h, z, uf, s)  # w^T theta, (13)
            if stage == 0:
                data.sliding[i] = s
            eps_hat = states[i]
            sigma = states[q + i]
            u_r = switching_function(s, data.robust_kind, data.boundary_width) * eps_hat - sigma * sigma  # (15)
            u[i] = fuzzy_output + u_r  # eq. (14)
            rates[i] = _eps_hat_rate(data, i, s, eps_hat)  # eq. (17)
            rates[q + i] = -data.delta0[i] * sigma  # sigma' = -delta0 sigma, eq. (18)

    @staticmethod
    def advance(data, weights, states):
        approximator_advance(data.approximator, weights)  # theta by eq. (16)
        for i in range(data.orders.shape[0]):
            if states[i] > data.eps_hat_max:  # projection of eps_hat (off: eps_hat_max = inf)
                states[i] = data.eps_hat_max

    @staticmethod
    def log(data, states, out):
        q = data.orders.shape[0]
        for i in range(q):
            out[0, i] = data.sliding[i]
            out[1, i] = states[i]
            out[2, i] = states[q + i]
            out[3, i] = theta_norm(data.approximator, i)


@numba.njit(cache=True, inline="always")
def _eps_hat_rate(data, i, s, eps_hat):
    """``eps_hat' = eta |s|`` (17), with the dead zone, leakage and projection options."""
    if abs(s) < data.dead_zone:
        return 0.0
    rate = data.eta[i] * abs(s)
    if data.leakage == SIGMA_MODIFICATION:
        rate -= data.leakage_gain * eps_hat
    elif data.leakage == E_MODIFICATION:
        rate -= data.eta[i] * data.leakage_gain * abs(s) * eps_hat
    if rate > 0.0 and eps_hat >= data.eps_hat_max:
        rate = 0.0
    return rate

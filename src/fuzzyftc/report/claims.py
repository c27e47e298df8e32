"""The paper's claims (Section 4.1, SPEC section 3) as checks on our runs.

Each claim states the paper's words, the quantity we measure, and an explicit criterion fixed
before looking at the numbers. "About X" claims hold if what we measure is at most 1.5 X
(a smaller deviation or a faster recovery also bears the claim out); "within X" claims hold if
the measured value is at most X. Torques are the commanded ``u`` of eq. (14), the signal of the
paper's panels G-H; the applied, faulty ``u^f`` is reported beside it.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass

import numpy as np

from ..metrics import peak, window

ABOUT = 1.5  # tolerance factor for "about X" claims


@dataclass(frozen=True)
class Claim:
    case: str
    text: str  # the paper's words
    measure: str  # what we measure
    criterion: str
    evaluate: Callable  # result -> (measured value, holds, detail)


def _worst(values):
    return float(np.max(values))


def _error_peak(result, start, end):
    mask = window(result.t, start, end)
    return _worst([peak(result.error[mask, i]) for i in range(result.plant.q)])


def _velocity_peaks(result) -> list[float]:
    """``max |y_di' - x_i2|`` over ``[T_f, T_f + 3 s]``, per joint."""
    tf = result.scenario.metrics.fault_time
    mask = window(result.t, tf, tf + 3.0)
    error = result.reference(1) - result.x[:, [o + 1 for o in result.plant.offsets]]
    return [peak(error[mask, i]) for i in range(result.plant.q)]


def _deviation(claimed):
    def evaluate(result):
        tf = result.scenario.metrics.fault_time
        value = _error_peak(result, tf, tf + 3.0)
        return value, value <= ABOUT * claimed, "max |e_i| over [T_f, T_f + 3 s], worst output"

    return evaluate


def _velocity_deviation(claimed):
    def evaluate(result):
        value = _worst(_velocity_peaks(result))
        return value, value <= ABOUT * claimed, "max |y_di' - x_i2| over [T_f, T_f + 3 s], worst output"

    return evaluate


def _velocity_change(claimed_per_joint):
    def evaluate(result):
        values = _velocity_peaks(result)
        holds = all(c / ABOUT <= v <= ABOUT * c for v, c in zip(values, claimed_per_joint))
        return (
            _worst(values),
            holds,
            "max |y_di' - x_i2| over [T_f, T_f + 3 s] per joint: " + ", ".join(f"{v:.3g}" for v in values),
        )

    return evaluate


def _recovery(claimed):
    def evaluate(result):
        m = result.metrics()
        value = max(v["recovery_time"] for v in m["outputs"].values())
        return value, value <= ABOUT * claimed, f"recovery_time into |e| < {m['band']} rad, worst output"

    return evaluate


_IDEAL_CACHE: dict = {}  # scenario without its controller -> ideal command (a tuner evaluates many gains)
_IDEAL_CACHE_SIZE = 16


def ideal_command(result) -> np.ndarray | None:
    """The command that tracks ``y_d`` exactly (see :func:`inverse_dynamics_command`), computed once
    per scenario without its controller: it does not depend on the controller, and the claims study
    evaluates thousands of gains on the same three cases."""
    # a diverged run stops early: its samples are part of the key
    key = (result.scenario.model_dump_json(exclude={"controller", "name", "description"}), result.t.size)
    if key not in _IDEAL_CACHE:
        if len(_IDEAL_CACHE) >= _IDEAL_CACHE_SIZE:
            _IDEAL_CACHE.pop(next(iter(_IDEAL_CACHE)))
        _IDEAL_CACHE[key] = inverse_dynamics_command(result)
    return _IDEAL_CACHE[key]


def inverse_dynamics_command(result) -> np.ndarray | None:
    """The command that tracks ``y_d`` exactly: inverse dynamics along the reference, through the faults.

    With ``x = x_d`` (the reference and its derivatives), ``f_i`` affine in ``u_i`` and the
    disturbance left out, exact tracking needs ``f_i(x_d, u^f) = y_di^(n)``, so
    ``u^f_i = (y_di^(n) - f_i(x_d, 0)) / b_i`` with ``b_i = f_i(x_d, 1) - f_i(x_d, 0)``, and the
    commanded ``u_i = (u^f_i - ubar_i) / rho_i`` (Table 1). A lower bound on the torque any
    controller must command to track; ``None`` if the plant is not affine in ``u`` or a fault
    depends on ``u``.
    """
    from ..simulation.engine import _actuator_faults

    plant = result.plant
    faults = _actuator_faults(result.scenario, plant)
    input_names = set(plant.input_names)
    uses_input = lambda p: p is not None and any(n in input_names or n.startswith("u[") for n in p.uses)
    if any(f.stuck or uses_input(f.rho) or uses_input(f.ubar) for f in faults):
        return None
    params = plant.pack_params(result.scenario.plant.params)
    derivs = [result.reference(k) for k in range(max(plant.orders) + 1)]
    q = plant.q
    out = np.empty((result.t.size, q))
    f0, f1, f2 = np.zeros(q), np.zeros(q), np.zeros(q)
    for k, tk in enumerate(result.t):
        x = np.array([derivs[j][k, i] for i, ni in enumerate(plant.orders) for j in range(ni)])
        plant.dynamics(tk, x, np.zeros(q), params, f0)
        plant.dynamics(tk, x, np.ones(q), params, f1)
        plant.dynamics(tk, x, np.full(q, 2.0), params, f2)
        if not np.allclose(f2 - f1, f1 - f0, rtol=1e-9, atol=1e-9):
            return None
        applied = np.array([derivs[ni][k, i] for i, ni in enumerate(plant.orders)]) - f0
        applied /= f1 - f0
        rho, ubar = np.ones(q), np.zeros(q)
        variables = np.concatenate([[tk], x, np.zeros(q)])
        for f in faults:
            if not f.start <= tk < f.end:
                continue
            targets = range(q) if f.target < 0 else [f.target]
            for i in targets:
                rho[i] *= f.rho(variables) if f.rho is not None else 1.0
                ubar[i] += f.ubar(variables) if f.ubar is not None else 0.0
        out[k] = (applied - ubar) / rho
    return out


def _torque_within(limit, start=None, end=math.inf):
    def evaluate(result):
        t0 = result.scenario.metrics.fault_time if start is None else start
        mask = window(result.t, t0, end)
        value = _worst([peak(result.u[mask, i]) for i in range(result.plant.q)])
        applied = _worst([peak(result.ua[mask, i]) for i in range(result.plant.q)])
        detail = f"max |u_i| over [{t0:g} s, {end:g} s]; applied |u^f| max {applied:.3g}"
        ideal = ideal_command(result)
        if ideal is not None:
            need = _worst([peak(ideal[mask, i]) for i in range(result.plant.q)])
            detail += (
                f"; exact tracking of y_d needs |u| up to {need:.3g} N·m over this window "
                "(inverse dynamics of eq. (38) through the faults, no disturbance)"
            )
        return value, value <= limit, detail

    return evaluate


def _bounded(result):
    m = result.metrics()
    return (
        bool(m["bounded"]),
        m["bounded"],
        ("no divergence" if m["bounded"] else f"diverged at t = {m['diverged_at']:g} s"),
    )


def _converges(result):
    band = result.scenario.metrics.band
    mask = result.t >= 0.75 * result.scenario.sim.T
    value = _worst([peak(result.error[mask, i]) for i in range(result.plant.q)])
    return (
        value,
        bool(result.metrics()["bounded"] and value <= band),
        (f"max |e_i| over the last quarter of the run, worst output (criterion: below the {band} rad band)"),
    )


def _small_errors(result):
    mask = result.t >= 5.0
    value = _worst([peak(result.error[mask, i]) for i in range(result.plant.q)])
    band = result.scenario.metrics.band
    return value, value <= band, f"max |e_i| for t >= 5 s (criterion: below the {band} rad band)"


SMOOTH_LIMIT = 10.0  # N·m/s; a 3 N·m sinusoid at 1 rad/s has a total variation of 1.9 N·m/s


def _smooth(result):
    value = _worst([v["chattering"] for v in result.metrics()["inputs"].values()])
    return (
        value,
        value <= SMOOTH_LIMIT,
        (f"chattering = sum |u_(k+1) - u_k| / T, worst input (criterion: <= {SMOOTH_LIMIT:g} N·m/s)"),
    )


def _common(case):
    return [
        Claim(case, "all signals in the closed loop remain bounded", "bounded", "no divergence", _bounded),
        Claim(case, "tracking errors converge to zero", "max |e| in the last quarter", "<= 0.05 rad", _converges),
    ]


CLAIMS = [
    Claim(
        "paper-case1",
        "good tracking performances with small tracking errors",
        "max |e| for t >= 5 s",
        "<= 0.05 rad",
        _small_errors,
    ),
    Claim(
        "paper-case1",
        "the applied control signal is smooth and bounded",
        "chattering of u",
        f"<= {SMOOTH_LIMIT:g} N·m/s",
        _smooth,
    ),
    *_common("paper-case1"),
    Claim(
        "paper-case2",
        "angle signals deviate from the desired trajectories by 0.1 rad",
        "peak |e| after T_f",
        f"<= {ABOUT * 0.1:g} rad",
        _deviation(0.1),
    ),
    Claim(
        "paper-case2",
        "after almost 1 s the controller compensates the faults",
        "recovery time",
        f"<= {ABOUT * 1.0:g} s",
        _recovery(1.0),
    ),
    Claim(
        "paper-case2",
        "angular velocities deviate almost 0.1 rad/s",
        "peak velocity error after T_f",
        f"<= {ABOUT * 0.1:g} rad/s",
        _velocity_deviation(0.1),
    ),
    Claim(
        "paper-case2",
        "the applied effort during the faulty stage is limited to 3 N·m",
        "max |u| for t >= T_f",
        "<= 3 N·m",
        _torque_within(3.0),
    ),
    *_common("paper-case2"),
    Claim(
        "paper-case3",
        "angle signals deviate from the desired trajectories by 0.5 rad",
        "peak |e| after T_f",
        f"<= {ABOUT * 0.5:g} rad",
        _deviation(0.5),
    ),
    Claim(
        "paper-case3",
        "after almost 4 s the controller compensates the faults",
        "recovery time",
        f"<= {ABOUT * 4.0:g} s",
        _recovery(4.0),
    ),
    Claim(
        "paper-case3",
        "at the fault the angular velocities change by 4 rad/s and 5 rad/s",
        "peak velocity error per joint",
        f"within a factor {ABOUT:g} of 4 and 5 rad/s",
        _velocity_change((4.0, 5.0)),
    ),
    Claim(
        "paper-case3",
        "the applied effort during [5 s, 12 s] is limited to 5 N·m",
        "max |u| over [5, 12] s",
        "<= 5 N·m",
        _torque_within(5.0, 5.0, 12.0),
    ),
    *_common("paper-case3"),
]


def evaluate_claims(results: dict) -> list[dict]:
    """Rows ``{case, claim, measure, criterion, measured, holds, detail}`` for the cases in ``results``."""
    rows = []
    for claim in CLAIMS:
        if claim.case not in results:
            continue
        value, holds, detail = claim.evaluate(results[claim.case])
        rows.append(
            {
                "case": claim.case,
                "claim": claim.text,
                "measure": claim.measure,
                "criterion": claim.criterion,
                "measured": value,
                "holds": bool(holds),
                "detail": detail,
            }
        )
    return rows

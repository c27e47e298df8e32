"""Metrics of one trajectory (SPEC section 4). Each is defined once, here, with its formula.

Notation: samples ``t_k = k dt``, ``k = 0 .. K-1``; tracking error ``e_i(t_k)`` (5) of output
``i``; commanded input ``u_i(t_k)``; fault time ``T_f``; horizon ``T = t_(K-1)``.
"""

from __future__ import annotations

import math

import numpy as np


def rmse(e: np.ndarray) -> float:
    """Root mean square ``sqrt(mean_k e_k^2)``; ``nan`` for an empty window."""
    return float(np.sqrt(np.mean(e**2))) if e.size else math.nan


def iae(t: np.ndarray, e: np.ndarray) -> float:
    """Integral of absolute error ``int |e| dt`` (trapezoidal rule)."""
    return float(np.trapezoid(np.abs(e), t)) if t.size > 1 else 0.0


def peak(values: np.ndarray) -> float:
    """``max_k |v_k|`` over a window; ``nan`` for an empty window."""
    return float(np.max(np.abs(values))) if values.size else math.nan


def recovery_time(t: np.ndarray, e: np.ndarray, t_fault: float, band: float, complete: bool = True) -> float:
    """Time after ``T_f`` until ``|e|`` stays below ``band`` for the rest of the run.

    ``min {tau >= 0 : |e(t)| < band for all t >= T_f + tau}``, measured on the samples: 0 if the
    error never leaves the band after the fault, ``inf`` if it is still outside at the end (or
    the run did not complete).
    """
    if not complete:
        return math.inf
    after = t >= t_fault
    outside = np.flatnonzero(after & (np.abs(e) >= band))
    if outside.size == 0:
        return 0.0
    last = outside[-1]
    if last == t.size - 1:
        return math.inf
    return float(t[last + 1] - t_fault)


def chattering(t: np.ndarray, u: np.ndarray) -> float:
    """Total variation per second ``sum_k |u_(k+1) - u_k| / T`` (N·m/s for a torque)."""
    if t.size < 2:
        return 0.0
    return float(np.sum(np.abs(np.diff(u))) / (t[-1] - t[0]))


def window(t: np.ndarray, start: float = -math.inf, end: float = math.inf) -> np.ndarray:
    """Boolean mask of the samples with ``start <= t <= end``."""
    return (t >= start) & (t <= end)


def compute_metrics(result) -> dict:
    """All metrics of ``result`` as a JSON-ready dict.

    Per output ``y_i``: ``rmse`` over the run, ``rmse_before_fault`` (``t < T_f``),
    ``rmse_after_fault`` (``t >= T_f``), ``rmse_last_quarter`` (``t >= 3T/4``),
    ``peak_after_fault``, ``recovery_time`` (``None`` in JSON when infinite, with
    ``recovered = false``), ``iae``; per input: ``u_peak``, ``u_rms``, ``ua_peak``,
    ``chattering``, final ``eps_hat``. Overall: ``bounded`` (the run completed and no state left
    ``sim.divergence_bound``), ``diverged_at``. Windows that do not exist (no fault) give ``None``.
    """
    sc = result.scenario
    t = result.t
    e = result.error
    t_fault = sc.metrics.fault_time
    band = sc.metrics.band
    complete = not result.diverged
    horizon = sc.sim.T
    last_quarter = t >= 0.75 * horizon
    outputs = {}
    for i, name in enumerate(result.plant.output_names):
        ei = e[:, i]
        entry = {
            "rmse": rmse(ei),
            "rmse_last_quarter": rmse(ei[last_quarter]),
            "iae": iae(t, ei),
            "max_abs_error": peak(ei),
        }
        if t_fault is not None:
            before, after = t < t_fault, t >= t_fault
            rec = recovery_time(t, ei, t_fault, band, complete)
            entry.update({
                "rmse_before_fault": rmse(ei[before]),
                "rmse_after_fault": rmse(ei[after]),
                "peak_after_fault": peak(ei[after]),
                "recovery_time": rec,
                "recovered": math.isfinite(rec),
            })
        outputs[name] = entry
    inputs = {}
    for i, name in enumerate(result.plant.input_names):
        ui = result.u[:, i]
        inputs[name] = {
            "u_peak": peak(ui),
            "u_rms": rmse(ui),
            "ua_peak": peak(result.ua[:, i]),
            "chattering": chattering(t, ui),
            "eps_hat_final": float(result.eps_hat[-1, i]) if t.size else math.nan,
        }
        if t_fault is not None:
            inputs[name]["u_peak_after_fault"] = peak(ui[t >= t_fault])
    return {
        "scenario": sc.name,
        "bounded": complete,
        "diverged_at": result.diverged_at,
        "fault_time": t_fault,
        "band": band,
        "T": horizon,
        "dt": sc.sim.dt,
        "samples": int(t.size),
        "outputs": outputs,
        "inputs": inputs,
    }


def to_json_ready(obj):
    """Replace non-finite floats by ``None`` (JSON has no ``inf``/``nan``)."""
    if isinstance(obj, dict):
        return {k: to_json_ready(v) for k, v in obj.items()}
    if isinstance(obj, (list, tuple)):
        return [to_json_ready(v) for v in obj]
    if isinstance(obj, float) and not math.isfinite(obj):
        return None
    return obj

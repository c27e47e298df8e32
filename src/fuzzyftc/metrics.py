"""Metrics of one trajectory (SPEC section 4). Each is defined once, here, with its formula.

Notation: samples ``t_k = k dt``, ``k = 0 .. K-1``; tracking error ``e_i(t_k) = y_di - y_i`` (5) of
output ``i`` (true output); commanded input ``u_i(t_k)``, applied input ``u^f_i(t_k)``; fault
time ``T_f``; horizon ``T``; recovery band ``b``.

Per output:

- ``rmse = sqrt(mean_k e_k^2)``, and over the windows ``t < T_f`` (``rmse_before_fault``),
  ``t >= T_f`` (``rmse_after_fault``), ``t >= 3T/4`` (``rmse_last_quarter``);
- ``peak_after_fault = max_{t_k >= T_f} |e_k|``; ``max_abs_error = max_k |e_k|``;
- ``recovery_time = min {tau >= 0 : |e(t_k)| < b for all t_k >= T_f + tau}`` on the samples:
  0 if the error never leaves the band after the fault, ``inf`` if it is outside at the last
  sample or the run did not complete;
- ``iae = int |e| dt`` by the trapezoidal rule.

Per input, with ``u`` the controller's command and ``L`` the actuator limit (``inf`` without
``[actuator] limit``): ``u_peak = max |u|``, ``u_peak_after_fault``, ``ua_peak = max |u^f|``,
``u_rms = sqrt(mean u^2)``, ``chattering = sum_k |u_(k+1) - u_k| / (t_(K-1) - t_0)`` (total
variation per second), ``saturated_time = dt #{k : |u_k| > L}``, ``energy = int sat_L(u)^2 dt``
(the delivered command, trapezoidal rule), and ``<state>_final`` for the states the controller
reports (DAFFTTC: ``eps_hat_final``). Overall: ``bounded`` (the run completed: nothing non-finite
and no state beyond ``sim.divergence_bound``) and ``diverged_at``.

The metrics are accumulated while the compiled loop runs (:func:`accumulate`), at every sample
whatever is kept of the trajectory, so that a batch that keeps metrics only needs memory that
does not grow with the horizon, and a batch entry's metrics are those of the same run alone.
:func:`finalize` turns the accumulators into the dictionary. Windows that do not exist (no
fault) are ``None``.
"""

from __future__ import annotations

import math
from typing import NamedTuple

import numba
import numpy as np

# accumulator columns per output
(
    SUM_E2,
    COUNT,
    SUM_E2_BEFORE,
    COUNT_BEFORE,
    SUM_E2_AFTER,
    COUNT_AFTER,
    SUM_E2_LAST,
    COUNT_LAST,
    PEAK_AFTER,
    LAST_OUTSIDE,
    SUM_ABS,
    FIRST_ABS,
    LAST_ABS,
    MAX_ABS,
) = range(14)
OUTPUT_FIELDS = 14
# accumulator columns per input
(PEAK_U, SUM_U2, PEAK_UA, VARIATION, PREVIOUS_U, PEAK_U_AFTER, SATURATED, SUM_US2, FIRST_US2, LAST_US2) = range(10)
INPUT_FIELDS = 10
# metric settings passed to the loop
FAULT_TIME, BAND, LAST_QUARTER_START = range(3)


class MetricState(NamedTuple):
    """The settings and accumulators the loop adds every sample to."""

    settings: np.ndarray  # (3,): FAULT_TIME (nan: none), BAND, LAST_QUARTER_START
    outputs: np.ndarray  # (q, OUTPUT_FIELDS)
    inputs: np.ndarray  # (q, INPUT_FIELDS)
    final_states: np.ndarray  # the controller's states at the last good sample


def new_accumulators(q: int) -> tuple[np.ndarray, np.ndarray]:
    """Zeroed ``(outputs, inputs)`` accumulators for ``q`` subsystems."""
    outputs = np.zeros((q, OUTPUT_FIELDS))
    outputs[:, LAST_OUTSIDE] = -1.0
    return outputs, np.zeros((q, INPUT_FIELDS))


def metric_settings(fault_time: float | None, band: float, horizon: float) -> np.ndarray:
    settings = np.empty(3)
    settings[FAULT_TIME] = np.nan if fault_time is None else fault_time
    settings[BAND] = band
    settings[LAST_QUARTER_START] = 0.75 * horizon
    return settings


@numba.njit(cache=True, inline="always")
def accumulate(k, t, error, u, ua, limit, settings, outputs, inputs):
    """Add sample ``k`` (time ``t``) to the accumulators; see the module docstring for the formulas."""
    t_fault = settings[FAULT_TIME]  # nan when there is no fault
    after = t >= t_fault
    before = t < t_fault
    last = t >= settings[LAST_QUARTER_START]
    for i in range(error.shape[0]):
        e = error[i]
        a = abs(e)
        e2 = e * e
        row = outputs[i]
        row[SUM_E2] += e2
        row[COUNT] += 1.0
        if before:
            row[SUM_E2_BEFORE] += e2
            row[COUNT_BEFORE] += 1.0
        if after:
            row[SUM_E2_AFTER] += e2
            row[COUNT_AFTER] += 1.0
            row[PEAK_AFTER] = max(row[PEAK_AFTER], a)
            if a >= settings[BAND]:
                row[LAST_OUTSIDE] = k
        if last:
            row[SUM_E2_LAST] += e2
            row[COUNT_LAST] += 1.0
        row[SUM_ABS] += a
        if k == 0:
            row[FIRST_ABS] = a
        row[LAST_ABS] = a
        row[MAX_ABS] = max(row[MAX_ABS], a)
    for i in range(u.shape[0]):
        row = inputs[i]
        row[PEAK_U] = max(row[PEAK_U], abs(u[i]))
        row[SUM_U2] += u[i] * u[i]
        row[PEAK_UA] = max(row[PEAK_UA], abs(ua[i]))
        if k > 0:
            row[VARIATION] += abs(u[i] - row[PREVIOUS_U])
        row[PREVIOUS_U] = u[i]
        if after:
            row[PEAK_U_AFTER] = max(row[PEAK_U_AFTER], abs(u[i]))
        if abs(u[i]) > limit[i]:
            row[SATURATED] += 1.0
        delivered = min(max(u[i], -limit[i]), limit[i])
        us2 = delivered * delivered
        row[SUM_US2] += us2
        if k == 0:
            row[FIRST_US2] = us2
        row[LAST_US2] = us2


def _root_mean_or_none(total: float, count: float):
    return math.sqrt(total / count) if count else None


def finalize(
    outputs: np.ndarray,
    inputs: np.ndarray,
    *,
    samples: int,
    dt: float,
    fault_time: float | None,
    complete: bool,
    output_names,
    input_names,
    final_states=None,
) -> tuple[dict, dict]:
    """``(per-output, per-input)`` metric dictionaries from the accumulators.

    A metric that is undefined for this run is ``None``: a window without samples (no sample
    after a fault that starts after the horizon), a total variation or integral over fewer than
    two samples, anything over zero samples.
    """
    per_output = {}
    for name, row in zip(output_names, outputs):
        entry = {
            "rmse": _root_mean_or_none(row[SUM_E2], row[COUNT]),
            "rmse_last_quarter": _root_mean_or_none(row[SUM_E2_LAST], row[COUNT_LAST]),
            "iae": dt * (row[SUM_ABS] - 0.5 * (row[FIRST_ABS] + row[LAST_ABS])) if samples > 1 else None,
            "max_abs_error": float(row[MAX_ABS]) if samples else None,
        }
        if fault_time is not None:
            after = row[COUNT_AFTER] > 0
            last_outside = int(row[LAST_OUTSIDE])
            if not after:
                recovery = None  # no sample at or after the fault: nothing to recover from, or to see
            elif not complete or last_outside == samples - 1:
                recovery = math.inf
            elif last_outside < 0:
                recovery = 0.0
            else:
                recovery = (last_outside + 1) * dt - fault_time
            entry.update(
                {
                    "rmse_before_fault": _root_mean_or_none(row[SUM_E2_BEFORE], row[COUNT_BEFORE]),
                    "rmse_after_fault": _root_mean_or_none(row[SUM_E2_AFTER], row[COUNT_AFTER]),
                    "peak_after_fault": float(row[PEAK_AFTER]) if after else None,
                    "recovery_time": recovery,
                    "recovered": None if recovery is None else math.isfinite(recovery),
                }
            )
        per_output[name] = entry
    per_input: dict[str, dict] = {}
    for name, row in zip(input_names, inputs):
        entry = {
            "u_peak": float(row[PEAK_U]) if samples else None,
            "u_rms": _root_mean_or_none(row[SUM_U2], samples),
            "ua_peak": float(row[PEAK_UA]) if samples else None,
            "chattering": float(row[VARIATION]) / ((samples - 1) * dt) if samples > 1 else None,
            "saturated_time": float(row[SATURATED]) * dt if samples else None,
            "energy": dt * (row[SUM_US2] - 0.5 * (row[FIRST_US2] + row[LAST_US2])) if samples > 1 else None,
        }
        for state, values in (final_states or {}).items():
            entry[f"{state}_final"] = float(values[len(per_input)]) if samples else None
        if fault_time is not None:
            entry["u_peak_after_fault"] = float(row[PEAK_U_AFTER]) if row[COUNT_AFTER] else None
        per_input[name] = entry
    return per_output, per_input


#: the metrics of an output that are a yes or no (or unknown), not a number
YES_OR_NO = frozenset({"recovered"})


def metrics_dict(
    scenario,
    plant,
    outputs,
    inputs,
    samples: int,
    diverged_at: float | None,
    final_states: dict | None = None,
    outcome: str = "completed",
    failure: str | None = None,
) -> dict:
    """The JSON-ready metrics of one run (see the module docstring); ``final_states`` maps a
    controller state to its values (one per input) at the last sample.

    ``outcome`` is ``completed``, ``diverged``, ``cancelled`` or ``plant_error``; ``valid`` is false
    when the run did not run its course for a reason other than divergence (cancelled, or the
    plant's function failed: ``failure`` says where), so that its numbers are not read as a result.
    """
    fault_time = scenario.metrics.fault_time
    per_output, per_input = finalize(
        outputs,
        inputs,
        samples=samples,
        dt=scenario.sim.dt,
        fault_time=fault_time,
        complete=outcome == "completed",
        output_names=plant.output_names,
        input_names=plant.input_names,
        final_states=final_states,
    )
    return {
        "scenario": scenario.name,
        "outcome": outcome,
        "valid": outcome in ("completed", "diverged"),
        "failure": failure,
        "bounded": outcome == "completed",
        "diverged_at": diverged_at,
        "fault_time": fault_time,
        "band": scenario.metrics.band,
        "T": scenario.sim.T,
        "dt": scenario.sim.dt,
        "samples": int(samples),
        "outputs": per_output,
        "inputs": per_input,
    }


def available_metrics(scenario, numeric: bool = False) -> set[str]:
    """The metric columns (``y1.rmse``, ``u1.energy``, ...) a run of ``scenario`` reports, known
    from its plant, controller and faults without running it; ``numeric``: only those that are
    numbers (not ``recovered``, a yes or no)."""
    from .controllers import get_controller
    from .plants import get_plant

    plant = get_plant(scenario.plant.name)
    controller = get_controller(scenario.controller.kind)
    outputs, inputs = new_accumulators(plant.q)
    finals = {name: np.zeros(plant.q) for name in controller.final_metrics}
    m = metrics_dict(scenario, plant, outputs, inputs, 2, None, finals)
    return {
        f"{name}.{key}"
        for group in ("outputs", "inputs")
        for name, values in m[group].items()
        for key, value in values.items()
        if not (numeric and key in YES_OR_NO)
    }


def peak(values: np.ndarray) -> float:
    """``max_k |v_k|`` over a window of samples; ``nan`` for an empty window."""
    return float(np.max(np.abs(values))) if values.size else math.nan


def window(t: np.ndarray, start: float = -math.inf, end: float = math.inf) -> np.ndarray:
    """Boolean mask of the samples with ``start <= t <= end``."""
    return (t >= start) & (t <= end)


def to_json_ready(obj):
    """Replace non-finite floats by ``None`` (JSON has no ``inf``/``nan``)."""
    if isinstance(obj, dict):
        return {k: to_json_ready(v) for k, v in obj.items()}
    if isinstance(obj, (list, tuple)):
        return [to_json_ready(v) for v in obj]
    if isinstance(obj, float) and not math.isfinite(obj):
        return None
    return obj

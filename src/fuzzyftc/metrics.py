"""Metrics of one trajectory (SPEC section 4). Each is defined once, here, with its formula.

Notation: samples ``t_k = k dt``, ``k = 0 .. K-1``; tracking error ``e_i(t_k) = y_di - y_i`` (5) of
output ``i`` (true output); the controller's command ``u_i(t_k)`` (*commanded*), the command the
actuator delivers ``sat_L(u_i)`` (limited to the actuator's range ``L``, ``inf`` without
``[actuator] limit``) and the torque that reaches the plant ``u^f_i(t_k)`` (*applied*: limited,
then faulty, Table 1); fault time ``T_f``; horizon ``T``; settling time ``T_s``
(``[metrics] settling_time``).

**Windows.** Every metric that sums or peaks over time is computed over each window ``W`` of
samples (:data:`WINDOWS`), its name the metric's with the window's suffix:

=================  ========================  ======================================================
window             samples                   meaning
=================  ========================  ======================================================
``whole`` (none)   all                       the run
``_transient``     ``t < T_s``               the swing-in from the initial state to the reference
``_steady``        ``T_s <= t < T_f``        after the swing-in, before any fault: the error level
                                             the loop keeps under disturbance and noise alone
``_before_fault``  ``t < T_f``               before the fault (transient included)
``_after_fault``   ``t >= T_f``              from the first fault's onset: what fault tolerance is
``_last_quarter``  ``t >= 3T/4``             the end of the run: what the loop converged to
=================  ========================  ======================================================

A window needs what defines it (``T_s``, ``T_f``); an undefined window's metrics are absent, a
defined window without samples gives ``None``.

Per output and window ``W`` (``#W`` samples):

- ``rmse = sqrt(sum_W e_k^2 / #W)``;
- ``iae = int_W |e| dt`` by the trapezoidal rule over the window's samples;
- ``peak_error = max_W |e_k|`` (aliases kept from SPEC section 4: ``max_abs_error`` is the
  whole run's, ``peak_after_fault`` the after-fault window's);
- ``recovery_time = min {tau >= 0 : |e(t_k)| < b_i for all t_k >= T_f + tau}`` on the samples:
  0 if the error never leaves the band after the fault, ``inf`` if it is outside at the last
  sample or the run did not complete. The band ``b_i`` is ``[metrics] band`` (one value, or one
  per output) with ``recovery = "band"``, or with ``recovery = "relative"`` ``k`` times what the
  run achieved before the fault, ``b_i = k max_steady |e_i|`` (``k = recovery_factor``): back
  within ``k`` times its own pre-fault error. ``recovery_band`` reports the band used.

Per input and window, with ``#W`` samples spanning ``(#W - 1) dt``:

- ``u_peak = max |u|``, ``ua_peak = max |u^f|``, ``u_rms = sqrt(mean u^2)`` (commanded);
- ``chattering = sum_W |u_(k+1) - u_k| / ((#W - 1) dt)``: the total variation per second of the
  *commanded* ``u``, which a discontinuous law can drive without bound;
- ``chattering_applied``: the same of the *applied* ``u^f``, the torque the plant receives (with
  no additive fault and ``rho <= 1`` it is at most ``2 L / dt``);
- ``saturated_time = dt #{k in W : |u_k| > L}``: how long the delivered torque sits at the limit;
- ``energy = int_W sat_L(u)^2 dt`` (the delivered command, trapezoidal rule);

and ``<state>_final`` for the states the controller reports (DAFFTTC: ``eps_hat_final``).
Overall: ``bounded`` (the run completed: nothing non-finite and no state beyond
``sim.divergence_bound``) and ``diverged_at``.

The metrics are accumulated while the compiled loop runs (:func:`accumulate`), at every sample
whatever is kept of the trajectory, so that a batch that keeps metrics only needs memory that
does not grow with the horizon, and a batch entry's metrics are those of the same run alone.
:func:`finalize` turns the accumulators into the dictionary.
"""

from __future__ import annotations

import math
from typing import NamedTuple

import numba
import numpy as np

#: the windows, in the order of the accumulators' second axis, with their name suffixes
WINDOWS = ("whole", "transient", "steady", "before_fault", "after_fault", "last_quarter")
WHOLE, TRANSIENT, STEADY, BEFORE_FAULT, AFTER_FAULT, LAST_QUARTER = range(len(WINDOWS))
WINDOW_SUFFIX = {name: "" if name == "whole" else f"_{name}" for name in WINDOWS}
#: accumulator fields per output and window (LAST_OUTSIDE: in the after-fault window only)
SUM_E2, COUNT, SUM_ABS, FIRST_ABS, LAST_ABS, PEAK, LAST_OUTSIDE = range(7)
OUTPUT_FIELDS = 7
#: accumulator fields per input and window (PREVIOUS_U, PREVIOUS_UA: in the whole window only)
(
    PEAK_U,
    SUM_U2,
    PEAK_UA,
    VARIATION,
    VARIATION_UA,
    SATURATED,
    SUM_US2,
    FIRST_US2,
    LAST_US2,
    INPUT_COUNT,
    PREVIOUS_U,
    PREVIOUS_UA,
) = range(12)
INPUT_FIELDS = 12
#: the recovery settings per output: the fixed band, and k of the relative band (0: fixed)
BAND, FACTOR = range(2)
RECOVERY_MODES = ("band", "relative")
#: names under which SPEC section 4 knows two of the peaks: alias -> (metric, window)
ALIASES = {"max_abs_error": ("peak_error", "whole"), "peak_after_fault": ("peak_error", "after_fault")}


class MetricState(NamedTuple):
    """The settings and accumulators the loop adds every sample to."""

    windows: np.ndarray  # (len(WINDOWS), 2): [start, end) of each window; NaN bounds: undefined
    recovery: np.ndarray  # (q, 2): BAND, FACTOR
    outputs: np.ndarray  # (q, len(WINDOWS), OUTPUT_FIELDS)
    inputs: np.ndarray  # (q, len(WINDOWS), INPUT_FIELDS)
    final_states: np.ndarray  # the controller's states at the last good sample


def window_bounds(fault_time: float | None, settling_time: float | None, horizon: float) -> np.ndarray:
    """``[start, end)`` of every window of :data:`WINDOWS`; a window that needs an undefined time
    gets NaN bounds, which no sample time satisfies."""
    nan = math.nan
    tf = nan if fault_time is None else float(fault_time)
    ts = nan if settling_time is None else float(settling_time)
    bounds = {
        "whole": (-math.inf, math.inf),
        "transient": (-math.inf, ts),
        "steady": (ts, tf),
        "before_fault": (-math.inf, tf),
        "after_fault": (tf, math.inf),
        "last_quarter": (0.75 * horizon, math.inf),
    }
    return np.array([bounds[name] for name in WINDOWS], dtype=np.float64)


def new_metric_state(scenario, q: int, final_states: int) -> MetricState:
    """Zeroed accumulators and the settings of ``scenario``'s ``[metrics]`` section for ``q``
    subsystems and ``final_states`` controller states."""
    cfg = scenario.metrics
    outputs = np.zeros((q, len(WINDOWS), OUTPUT_FIELDS))
    outputs[:, :, LAST_OUTSIDE] = -1.0
    recovery = np.zeros((q, 2))
    recovery[:, BAND] = cfg.band if isinstance(cfg.band, (int, float)) else list(cfg.band)
    recovery[:, FACTOR] = cfg.recovery_factor if cfg.recovery == "relative" else 0.0
    return MetricState(
        window_bounds(cfg.fault_time, cfg.settling_time, scenario.sim.T),
        recovery,
        outputs,
        np.zeros((q, len(WINDOWS), INPUT_FIELDS)),
        np.zeros(final_states),
    )


@numba.njit(cache=True, inline="always")
def accumulate(k, t, error, u, ua, limit, metrics):
    """Add sample ``k`` (time ``t``) to the accumulators; see the module docstring for the formulas."""
    windows, outputs, inputs = metrics.windows, metrics.outputs, metrics.inputs
    for w in range(windows.shape[0]):
        if not (windows[w, 0] <= t < windows[w, 1]):  # NaN bounds: never
            continue
        for i in range(error.shape[0]):
            a = abs(error[i])
            row = outputs[i, w]
            if row[COUNT] == 0.0:
                row[FIRST_ABS] = a
            row[SUM_E2] += error[i] * error[i]
            row[COUNT] += 1.0
            row[SUM_ABS] += a
            row[LAST_ABS] = a
            row[PEAK] = max(row[PEAK], a)
        for i in range(u.shape[0]):
            row = inputs[i, w]
            previous = inputs[i, WHOLE]
            if row[INPUT_COUNT] > 0.0:  # the window's previous sample is the run's previous sample
                row[VARIATION] += abs(u[i] - previous[PREVIOUS_U])
                row[VARIATION_UA] += abs(ua[i] - previous[PREVIOUS_UA])
            row[INPUT_COUNT] += 1.0
            row[PEAK_U] = max(row[PEAK_U], abs(u[i]))
            row[SUM_U2] += u[i] * u[i]
            row[PEAK_UA] = max(row[PEAK_UA], abs(ua[i]))
            if abs(u[i]) > limit[i]:
                row[SATURATED] += 1.0
            delivered = min(max(u[i], -limit[i]), limit[i])
            us2 = delivered * delivered
            if row[INPUT_COUNT] == 1.0:
                row[FIRST_US2] = us2
            row[SUM_US2] += us2
            row[LAST_US2] = us2
    if t >= windows[AFTER_FAULT, 0]:  # recovery: the steady window is complete by the fault's onset
        for i in range(error.shape[0]):
            band = metrics.recovery[i, BAND]
            if metrics.recovery[i, FACTOR] > 0.0:
                band = metrics.recovery[i, FACTOR] * outputs[i, STEADY, PEAK]
            if abs(error[i]) >= band:
                outputs[i, AFTER_FAULT, LAST_OUTSIDE] = k
    for i in range(u.shape[0]):
        inputs[i, WHOLE, PREVIOUS_U] = u[i]
        inputs[i, WHOLE, PREVIOUS_UA] = ua[i]


def _root_mean_or_none(total: float, count: float):
    return math.sqrt(total / count) if count else None


def _defined(windows: np.ndarray) -> list[tuple[int, str]]:
    """``(index, suffix)`` of the windows whose bounds are defined."""
    return [(w, WINDOW_SUFFIX[name]) for w, name in enumerate(WINDOWS) if not np.isnan(windows[w]).any()]


def _trapezoid(total: float, first: float, last: float, count: float, dt: float):
    """``dt (sum - (first + last) / 2)``: the trapezoidal integral of a window's samples."""
    return dt * (total - 0.5 * (first + last)) if count > 1 else None


def finalize(
    outputs: np.ndarray,
    inputs: np.ndarray,
    *,
    windows: np.ndarray,
    recovery: np.ndarray,
    samples: int,
    dt: float,
    complete: bool,
    output_names,
    input_names,
    final_states=None,
) -> tuple[dict, dict]:
    """``(per-output, per-input)`` metric dictionaries from the accumulators.

    A metric that is undefined for this run is ``None``: a window without samples (no sample
    after a fault that starts after the horizon), a total variation or integral over fewer than
    two samples, anything over zero samples. A window that is not defined (no fault, no settling
    time) has no entries.
    """
    defined = _defined(windows)
    fault = not np.isnan(windows[AFTER_FAULT, 0])
    per_output = {}
    for i, name in enumerate(output_names):
        entry: dict = {}
        for w, suffix in defined:
            row = outputs[i, w]
            entry[f"rmse{suffix}"] = _root_mean_or_none(row[SUM_E2], row[COUNT])
            entry[f"iae{suffix}"] = _trapezoid(row[SUM_ABS], row[FIRST_ABS], row[LAST_ABS], row[COUNT], dt)
            entry[f"peak_error{suffix}"] = float(row[PEAK]) if row[COUNT] else None
        for alias, (metric, window) in ALIASES.items():
            key = f"{metric}{WINDOW_SUFFIX[window]}"
            if key in entry:
                entry[alias] = entry[key]
        if fault:
            after = outputs[i, AFTER_FAULT]
            last_outside = int(after[LAST_OUTSIDE])
            band = float(recovery[i, BAND])
            if recovery[i, FACTOR] > 0.0:
                steady = outputs[i, STEADY]
                band = float(recovery[i, FACTOR] * steady[PEAK]) if steady[COUNT] else math.nan
            if not after[COUNT] or not math.isfinite(band):
                # no sample at or after the fault (nothing to recover from, or to see), or no
                # sample of the steady window to measure the relative band on
                recovery_time = None
            elif not complete or last_outside == samples - 1:
                recovery_time = math.inf
            elif last_outside < 0:
                recovery_time = 0.0
            else:
                recovery_time = (last_outside + 1) * dt - float(windows[AFTER_FAULT, 0])
            entry["recovery_band"] = band if math.isfinite(band) else None
            entry["recovery_time"] = recovery_time
            entry["recovered"] = None if recovery_time is None else math.isfinite(recovery_time)
        per_output[name] = entry
    per_input: dict[str, dict] = {}
    for i, name in enumerate(input_names):
        entry = {}
        for w, suffix in defined:
            row = inputs[i, w]
            count = row[INPUT_COUNT]
            span = (count - 1) * dt
            entry[f"u_peak{suffix}"] = float(row[PEAK_U]) if count else None
            entry[f"ua_peak{suffix}"] = float(row[PEAK_UA]) if count else None
            entry[f"u_rms{suffix}"] = _root_mean_or_none(row[SUM_U2], count)
            entry[f"chattering{suffix}"] = float(row[VARIATION]) / span if count > 1 else None
            entry[f"chattering_applied{suffix}"] = float(row[VARIATION_UA]) / span if count > 1 else None
            entry[f"saturated_time{suffix}"] = float(row[SATURATED]) * dt if count else None
            entry[f"energy{suffix}"] = _trapezoid(row[SUM_US2], row[FIRST_US2], row[LAST_US2], count, dt)
        for state, values in (final_states or {}).items():
            entry[f"{state}_final"] = float(values[i]) if samples else None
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
    state = new_metric_state(scenario, plant.q, 0)
    per_output, per_input = finalize(
        outputs,
        inputs,
        windows=state.windows,
        recovery=state.recovery,
        samples=samples,
        dt=scenario.sim.dt,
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
        "fault_time": scenario.metrics.fault_time,
        "settling_time": scenario.metrics.settling_time,
        "recovery": scenario.metrics.recovery,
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
    state = new_metric_state(scenario, plant.q, 0)
    finals = {name: np.zeros(plant.q) for name in controller.final_metrics}
    m = metrics_dict(scenario, plant, state.outputs, state.inputs, 2, None, finals)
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

"""The metric windows against closed forms: the streaming accumulators of fuzzyftc.metrics fed
a signal whose integrals, peaks and total variation are known exactly, window by window; the
relative recovery band; the applied torque's chattering bounded by 2 L / dt in a real run."""

import math

import numpy as np
import pytest

import fuzzyftc
from fuzzyftc.metrics import WINDOWS, accumulate, finalize, new_metric_state

PI = math.pi


def sample_times(scenario):
    return np.arange(scenario.sim.steps + 1) * scenario.sim.dt


def feed(scenario, error, u, ua, limit):
    """Run the loop's accumulator over the samples of ``error``, ``u``, ``ua`` (rows: samples, at
    the scenario's ``t_k = k dt``) and return the finalised ``(per-output, per-input)`` metrics."""
    state = new_metric_state(scenario, 2, 0)
    t = sample_times(scenario)
    for k in range(t.size):
        accumulate(k, t[k], error[k], u[k], ua[k], limit, state)
    return finalize(
        state.outputs, state.inputs, windows=state.windows, recovery=state.recovery, samples=t.size,
        dt=scenario.sim.dt, complete=True, output_names=("y1", "y2"), input_names=("u1", "u2"),
    )


def sine_scenario(**metrics):
    """Windows on whole periods of sin t: transient [0, pi), steady [pi, 2 pi), fault at 2 pi,
    horizon 8 pi (last quarter [6 pi, 8 pi])."""
    return fuzzyftc.load_scenario("paper-case1", {
        "sim.T": 8 * PI, "sim.dt": 8 * PI / 25_000, "metrics.fault_time": 2 * PI,
        "metrics.settling_time": PI, **{f"metrics.{k}": v for k, v in metrics.items()},
    })


def test_windows_of_a_sine_match_their_closed_forms():
    """e = sin t; u = 2 sin t, limit 1, the applied torque sat(u): per window of length
    ``length`` (whole half periods), rms(e) = 1/sqrt 2, iae = 2 per half period, peak 1; the
    command saturates where |sin t| > 1/2 (2/3 of the time), its delivered energy is
    4 pi/3 - sqrt 3 per half period, its total variation 4 per half period (2 for sat(u))."""
    scenario = sine_scenario()
    dt = scenario.sim.dt
    s = np.sin(sample_times(scenario))
    u = np.column_stack([2 * s, 2 * s])
    outputs, inputs = feed(scenario, np.column_stack([s, -s]), u, np.clip(u, -1.0, 1.0), np.ones(2))
    halves = {"": 8, "_transient": 1, "_steady": 1, "_before_fault": 2, "_after_fault": 6, "_last_quarter": 2}
    assert set(halves) == {"" if w == "whole" else f"_{w}" for w in WINDOWS}
    tol = 5 * dt  # the samples' rectangle and trapezoid rules on whole half periods
    for suffix, n in halves.items():
        length = n * PI
        for y in ("y1", "y2"):
            m = outputs[y]
            assert m[f"rmse{suffix}"] == pytest.approx(1 / math.sqrt(2), abs=tol), suffix
            assert m[f"iae{suffix}"] == pytest.approx(2 * n, abs=tol), suffix
            assert m[f"peak_error{suffix}"] == pytest.approx(1.0, abs=1e-6), suffix
        m = inputs["u1"]
        # a sample counts for dt: each of the 2n crossings of |u| = 1 is off by at most dt
        assert m[f"saturated_time{suffix}"] == pytest.approx(2 / 3 * length, abs=(2 * n + 1) * dt), suffix
        assert m[f"energy{suffix}"] == pytest.approx(n * (4 * PI / 3 - math.sqrt(3)), abs=tol), suffix
        assert m[f"chattering{suffix}"] == pytest.approx(4 * n / length, rel=1e-3), suffix
        assert m[f"chattering_applied{suffix}"] == pytest.approx(2 * n / length, rel=1e-3), suffix
        assert m[f"u_peak{suffix}"] == pytest.approx(2.0, abs=1e-5)
        assert m[f"ua_peak{suffix}"] == pytest.approx(1.0)
        assert m[f"u_rms{suffix}"] == pytest.approx(math.sqrt(2), abs=tol)
    # the SPEC's names of two peaks are the windows' own
    assert outputs["y1"]["max_abs_error"] == outputs["y1"]["peak_error"]
    assert outputs["y1"]["peak_after_fault"] == outputs["y1"]["peak_error_after_fault"]


def test_undefined_windows_are_absent_and_a_zero_command_peaks_at_zero():
    """No settling time: no transient or steady entries. A command exactly 0 after the fault has
    u_peak_after_fault 0.0 (not None: the window has samples)."""
    scenario = fuzzyftc.load_scenario("paper-case2", {"sim.T": 2.0, "faults.0.start": 1.0, "faults.1.start": 1.0,
                                                     "faults.2.start": 1.0, "faults.3.start": 1.0})
    t = sample_times(scenario)
    u = np.where(t[:, None] < 1.0, 1.0, 0.0) * np.ones((1, 2))
    outputs, inputs = feed(scenario, np.zeros((t.size, 2)), u, u, np.full(2, np.inf))
    assert "rmse_transient" not in outputs["y1"] and "rmse_steady" not in outputs["y1"]
    assert "rmse_after_fault" in outputs["y1"] and "chattering_transient" not in inputs["u1"]
    assert inputs["u1"]["u_peak_after_fault"] == 0.0
    assert inputs["u1"]["u_peak_before_fault"] == 1.0
    # one step of 1 between the last sample before the fault and the first after: in the whole
    # run's total variation, in neither window's
    assert inputs["u1"]["chattering"] == pytest.approx(1.0 / 2.0)
    assert inputs["u1"]["chattering_before_fault"] == 0.0 == inputs["u1"]["chattering_after_fault"]


def test_relative_recovery_band_is_k_times_the_steady_peak():
    """Steady error 0.01 sin t (peak 0.01 over [pi, 2 pi)), then 0.5 exp(-(t - T_f)) after the
    fault: with k = 2 the band is 0.02 and the error stays inside from tau = ln 25 on; the fixed
    band of 0.05 gives ln 10."""
    for mode, band, expected in (("relative", 0.02, math.log(25.0)), ("band", 0.05, math.log(10.0))):
        scenario = sine_scenario(recovery=mode, recovery_factor=2.0, band=0.05)
        t = sample_times(scenario)
        e = np.where(t < 2 * PI, 0.01 * np.sin(t), 0.5 * np.exp(-(t - 2 * PI)))
        zero = np.zeros((t.size, 2))
        outputs, _ = feed(scenario, np.column_stack([e, e]), zero, zero, np.full(2, np.inf))
        assert outputs["y1"]["recovery_band"] == pytest.approx(band, rel=1e-6), mode
        assert outputs["y1"]["recovery_time"] == pytest.approx(expected, abs=2 * scenario.sim.dt), mode


def test_relative_recovery_needs_a_steady_window():
    with pytest.raises(fuzzyftc.ScenarioError, match="give metrics.settling_time"):
        fuzzyftc.load_scenario("paper-case3", {"metrics.recovery": "relative"})
    with pytest.raises(fuzzyftc.ScenarioError, match="settling_time = 6 is not before the fault at 5 s"):
        fuzzyftc.load_scenario("paper-case3", {"metrics.recovery": "relative", "metrics.settling_time": 6.0})
    with pytest.raises(fuzzyftc.ScenarioError, match="metrics.band"):
        fuzzyftc.load_scenario("paper-case3", {"metrics.band": [0.1, 0.2, 0.3]})


def test_applied_chattering_is_bounded_by_the_actuator_while_the_command_is_not():
    """The paper's sign law with a large eta and an actuator limit of 50 N·m, no additive fault:
    the commanded u chatters far beyond what an actuator can follow; the torque that reaches the
    plant changes by at most 2 L per step, so its chattering is at most 2 L / dt = 1e4 N·m/s."""
    limit = 50.0
    scenario = fuzzyftc.load_scenario("paper-case1", {"actuator.limit": limit, "controller.eta": 40.0,
                                                     "sim.T": 10.0})
    m = fuzzyftc.simulate(scenario).metrics()
    bound = 2 * limit / scenario.sim.dt
    commanded = [v["chattering"] for v in m["inputs"].values()]
    applied = [v["chattering_applied"] for v in m["inputs"].values()]
    assert max(commanded) > bound  # the commanded signal is not bounded by the actuator
    assert all(0 < a <= bound for a in applied)
    assert all(a <= c for a, c in zip(applied, commanded))  # limiting never adds variation

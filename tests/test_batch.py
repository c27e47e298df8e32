"""simulate_batch: entries identical to single runs in every keep mode; streaming metrics against
their formulas computed independently with NumPy from the full trajectory."""

import math

import numpy as np
import pytest

import fuzzyftc

FIELDS = ("x", "z", "u", "ua", "uf", "s", "eps_hat", "sigma", "theta_norm", "yd", "disturbance")


def scenarios():
    base = "paper-case3"
    return [
        fuzzyftc.load_scenario(base, {"sim.T": 6.0, "seed": 1}),
        fuzzyftc.load_scenario(base, {"sim.T": 6.0, "seed": 7, "faults.0.value": 1.5}),
        fuzzyftc.load_scenario(base, {"sim.T": 6.0, "controller.gamma": 3.0, "faults.1.start": 4.0}),
        fuzzyftc.load_scenario(base, {"sim.T": 6.0, "controller.robust_term": "tanh", "plant.x0": [0.1, 0.0, -0.2, 0.0]}),
        fuzzyftc.load_scenario("paper-case1", {"sim.T": 6.0, "sim.mode": "sampled", "sim.substeps": 2}),
    ]


@pytest.fixture(scope="module")
def singles():
    return [fuzzyftc.simulate(sc) for sc in scenarios()]


def test_full_batch_entries_are_bit_identical_to_single_runs(singles):
    batch = fuzzyftc.simulate_batch(scenarios(), keep="full", workers=2)
    assert len(batch) == len(singles)
    for one, entry in zip(singles, batch):
        for name in FIELDS:
            assert np.array_equal(getattr(one, name), getattr(entry, name)), name
        assert entry.metrics() == one.metrics()


def test_decimated_batch_keeps_every_dth_sample_and_all_metrics(singles):
    batch = fuzzyftc.simulate_batch(scenarios(), keep="decimated", decimate=7, workers=2)
    for one, entry in zip(singles, batch):
        assert np.array_equal(entry.t, one.t[::7])
        for name in FIELDS:
            assert np.array_equal(getattr(entry, name), getattr(one, name)[::7]), name
        assert entry.metrics() == one.metrics()  # metrics use every sample, not the kept ones
        assert len(entry.to_pandas()) == len(one.t[::7])


def test_metrics_only_batch_equals_single_metrics(singles):
    batch = fuzzyftc.simulate_batch(scenarios(), keep="metrics", workers=2)
    for one, entry in zip(singles, batch):
        assert isinstance(entry, fuzzyftc.RunSummary)
        assert entry.metrics() == one.metrics()
    frame = fuzzyftc.metrics_frame(batch)
    assert len(frame) == len(batch)
    assert np.allclose(frame["y1.rmse"], [r.metrics()["outputs"]["y1"]["rmse"] for r in singles], rtol=0, atol=0)


def test_batch_progress_and_bad_arguments():
    calls = []
    fuzzyftc.simulate_batch(scenarios()[:2], keep="metrics", progress=calls.append)
    assert calls == [1, 1]
    with pytest.raises(ValueError, match="keep = 'all'.*'full', 'decimated', 'metrics'"):
        fuzzyftc.simulate_batch(scenarios()[:1], keep="all")
    with pytest.raises(ValueError, match="decimate = 0"):
        fuzzyftc.simulate_batch(scenarios()[:1], keep="decimated", decimate=0)
    assert fuzzyftc.simulate_batch([], keep="metrics") == []


def test_diverging_entry_is_marked_in_every_mode():
    sc = fuzzyftc.load_scenario("paper-case3", {"sim.divergence_bound": 0.8})
    one = fuzzyftc.simulate(sc)
    summary = fuzzyftc.simulate_batch([sc], keep="metrics")[0]
    assert one.diverged and summary.diverged and summary.diverged_at == one.diverged_at
    assert summary.metrics() == one.metrics() and summary.metrics()["bounded"] is False


# --- streaming metrics against NumPy formulas written out from the trajectory -----------------

def numpy_metrics(result):
    """Every metric of every window, computed from the logged trajectory with NumPy (the formulas
    of fuzzyftc.metrics written again, independently of the streaming accumulators)."""
    t, e, u, ua = result.t, result.error, result.u, result.ua
    sc = result.scenario
    tf, ts, T = sc.metrics.fault_time, sc.metrics.settling_time, sc.sim.T
    limit = sc.actuator_limits(u.shape[1])
    windows = {"": np.ones(t.size, bool), "_last_quarter": t >= 0.75 * T}
    if tf is not None:
        windows.update({"_before_fault": t < tf, "_after_fault": t >= tf})
    if ts is not None:
        windows["_transient"] = t < ts
    if ts is not None and tf is not None:
        windows["_steady"] = (t >= ts) & (t < tf)
    out = {}
    for i in range(e.shape[1]):
        ei, ui, uai = e[:, i], u[:, i], ua[:, i]
        delivered = np.clip(ui, -limit[i], limit[i])
        y, inp = {}, {"eps_hat_final": result.eps_hat[-1, i]}
        for suffix, w in windows.items():
            tw = t[w]
            y[f"rmse{suffix}"] = np.sqrt(np.mean(ei[w] ** 2))
            y[f"iae{suffix}"] = np.trapezoid(np.abs(ei[w]), tw)
            y[f"peak_error{suffix}"] = np.max(np.abs(ei[w]))
            inp[f"u_peak{suffix}"] = np.max(np.abs(ui[w]))
            inp[f"ua_peak{suffix}"] = np.max(np.abs(uai[w]))
            inp[f"u_rms{suffix}"] = np.sqrt(np.mean(ui[w] ** 2))
            inp[f"chattering{suffix}"] = np.sum(np.abs(np.diff(ui[w]))) / (tw[-1] - tw[0])
            inp[f"chattering_applied{suffix}"] = np.sum(np.abs(np.diff(uai[w]))) / (tw[-1] - tw[0])
            inp[f"saturated_time{suffix}"] = sc.sim.dt * np.count_nonzero(np.abs(ui[w]) > limit[i])
            inp[f"energy{suffix}"] = np.trapezoid(delivered[w] ** 2, tw)
        y["max_abs_error"], y["peak_after_fault"] = y["peak_error"], y["peak_error_after_fault"]
        if sc.metrics.recovery == "relative":
            band = sc.metrics.recovery_factor * y["peak_error_steady"]
        else:
            band = sc.metrics.band
        outside = np.flatnonzero(windows["_after_fault"] & (np.abs(ei) >= band))
        if outside.size == 0:
            y["recovery_time"] = 0.0
        elif outside[-1] == t.size - 1:
            y["recovery_time"] = math.inf
        else:
            y["recovery_time"] = t[outside[-1] + 1] - tf
        y["recovery_band"] = band
        out[f"y{i + 1}"], out[f"u{i + 1}"] = y, inp
    return out


@pytest.mark.parametrize("case,overrides", [
    ("paper-case2", {}),
    ("paper-case3", {"sim.T": 11.0, "metrics.settling_time": 2.0}),
    ("paper-case3", {"controller.robust_term": "tanh", "metrics.band": 0.3}),
    ("paper-case3", {"controller.robust_term": "tanh", "actuator.limit": 20.0, "metrics.settling_time": 1.5,
                     "metrics.recovery": "relative", "metrics.recovery_factor": 3.0}),
])
def test_streaming_metrics_match_numpy_formulas(case, overrides):
    result = fuzzyftc.simulate(fuzzyftc.load_scenario(case, overrides))
    m = result.metrics()
    expected = numpy_metrics(result)
    for name, values in expected.items():
        group = m["outputs"] if name.startswith("y") else m["inputs"]
        windowed = {k for k in group[name] if k not in ("recovered",)}
        assert windowed == set(values), (name, windowed ^ set(values))  # no metric left unchecked
        for key, value in values.items():
            measured = group[name][key]
            if math.isinf(value):
                assert math.isinf(measured), (name, key)
            else:
                assert math.isclose(measured, value, rel_tol=1e-12, abs_tol=1e-14), (name, key, measured, value)
    # the band case recovers: a finite recovery time that the formula confirms
    if overrides.get("metrics.band") == 0.3:
        assert any(math.isfinite(m["outputs"][y]["recovery_time"]) for y in ("y1", "y2"))
    if "actuator.limit" in overrides:  # the limit acts: saturation and a bounded applied torque
        assert max(v["saturated_time"] for v in m["inputs"].values()) > 0


def test_runs_in_lanes_are_bit_identical_to_single_runs(singles):
    """``lanes=True``: the DAFFTTC runs of a metrics-only batch go through the lanes loop in groups
    (padded to 8), the sampled-mode run and a projected-theta run alone; every entry has exactly
    the metrics of ``simulate`` (including a diverging lane and a leakage group of its own)."""
    extra = [
        fuzzyftc.load_scenario("paper-case3", {"sim.T": 6.0, "controller.leakage": "sigma",
                                               "controller.leakage_gain": 0.1, "controller.dead_zone": 0.01}),
        fuzzyftc.load_scenario("paper-case3", {"sim.T": 6.0, "controller.leakage": "e",
                                               "controller.leakage_gain": 0.05, "seed": 4}),
        fuzzyftc.load_scenario("paper-case3", {"sim.T": 6.0, "controller.theta_radius": 0.5}),
        fuzzyftc.load_scenario("paper-case3", {"sim.T": 6.0, "seed": 2, "sim.divergence_bound": 0.6}),  # diverges
    ]
    batch = fuzzyftc.simulate_batch(scenarios() + extra, keep="metrics", workers=2, lanes=True)
    expected = singles + [fuzzyftc.simulate(sc) for sc in extra]
    for entry, one in zip(batch, expected):
        assert isinstance(entry, fuzzyftc.RunSummary)
        assert entry.metrics() == one.metrics()
        assert entry.outcome == one.outcome and entry.samples == one.samples
    assert batch[-1].metrics()["bounded"] is False
    from fuzzyftc.simulation.lanes import lanes_key
    from fuzzyftc.simulation.engine import compile_scenario

    keys = [lanes_key(compile_scenario(sc), 0) for sc in scenarios() + extra]
    assert keys[0] == keys[1] == keys[2] == keys[3] == keys[8]  # one group (padded), values differ
    assert keys[4] is None and keys[7] is None  # sampled mode; theta projection
    assert keys[5] not in (None, keys[0]) and keys[6] not in (None, keys[0], keys[5])

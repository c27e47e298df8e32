"""Determinism (same scenario and seed -> identical bits) and divergence detection (SPEC 5)."""

import hashlib
import math
import os
import subprocess
import sys

import numpy as np
import pytest

import fuzzyftc
from fuzzyftc.scenarios import validate_scenario
from fuzzyftc.simulation.result import LOG_FIELDS

SHORT = {"sim.T": 2.0}


def arrays_equal(a, b):
    for name in LOG_FIELDS + ("t", "yd", "disturbance"):
        assert np.array_equal(getattr(a, name), getattr(b, name)), name
    assert a.signals.keys() == b.signals.keys()
    for name in a.signals:
        assert np.array_equal(a.signals[name], b.signals[name]), name


RUN_AND_HASH = """
import hashlib, sys, fuzzyftc
scenario = fuzzyftc.load_scenario("paper-case3")
single = fuzzyftc.simulate(scenario)
batch = fuzzyftc.simulate_batch([scenario, scenario.replace({"seed": scenario.seed + 1})])
print(hashlib.sha1(single.x.tobytes()).hexdigest(), hashlib.sha1(batch[0].x.tobytes()).hexdigest())
"""


def test_compiled_and_cached_loops_give_the_same_bits(tmp_path):
    # the first process compiles the loop and writes it to an empty cache, the second loads it:
    # a run's bits must not depend on which (they did while the loop was built with reassociation)
    env = {**os.environ, "NUMBA_CACHE_DIR": str(tmp_path / "cache")}
    runs = [subprocess.run([sys.executable, "-c", RUN_AND_HASH], env=env, capture_output=True, text=True,
                           timeout=600) for _ in range(2)]
    for run in runs:
        assert run.returncode == 0, run.stderr
    assert any((tmp_path / "cache").rglob("*closed_loop*.nbc"))  # the second process had a cache to load
    compiled, cached = (run.stdout.split() for run in runs)
    here = fuzzyftc.simulate(fuzzyftc.load_scenario("paper-case3"))
    assert compiled == cached == [hashlib.sha1(here.x.tobytes()).hexdigest()] * 2


RUN_LANES_AND_HASH = """
import hashlib, fuzzyftc, numpy as np
base = fuzzyftc.load_scenario("paper-case3", {"sim.T": 2.0, "faults.0.start": 0.5})
batch = fuzzyftc.simulate_batch([base.replace({"seed": s}) for s in range(8)], keep="metrics", lanes=True)
print(" ".join(hashlib.sha1(np.concatenate([a.ravel() for a in r.accumulators]).tobytes()).hexdigest()
               for r in batch))
"""


def test_compiled_and_cached_lanes_give_the_same_bits(tmp_path):
    # the same for the lanes path of simulate_batch: compiled, loaded from the cache, and each
    # entry against its run alone (one run per call, in this process)
    env = {**os.environ, "NUMBA_CACHE_DIR": str(tmp_path / "cache")}
    runs = [subprocess.run([sys.executable, "-c", RUN_LANES_AND_HASH], env=env, capture_output=True, text=True,
                           timeout=900) for _ in range(2)]
    for run in runs:
        assert run.returncode == 0, run.stderr
    assert any((tmp_path / "cache").rglob("*lanes_loop*.nbc"))
    compiled, cached = (run.stdout.split() for run in runs)
    base = fuzzyftc.load_scenario("paper-case3", {"sim.T": 2.0, "faults.0.start": 0.5})
    alone = fuzzyftc.simulate_batch([base.replace({"seed": s}) for s in range(8)], keep="metrics", lanes=False)
    here = [hashlib.sha1(np.concatenate([a.ravel() for a in r.accumulators]).tobytes()).hexdigest() for r in alone]
    assert compiled == cached == here
    assert len(set(here)) == 8  # the seeds give different runs, so the comparison can fail


@pytest.mark.parametrize("preset", ["paper-case1", "paper-case3"])
def test_same_seed_bit_identical(preset):
    sc = fuzzyftc.load_scenario(preset, SHORT)
    a = fuzzyftc.simulate(sc)
    b = fuzzyftc.simulate(fuzzyftc.load_scenario(preset, SHORT))
    for name in ("x", "u", "ua", "eps_hat"):
        assert np.array_equal(getattr(a, name), getattr(b, name)), name
    arrays_equal(a, b)
    # the disturbance is really random (variance 1.2), so equality is not trivial
    assert np.std(a.disturbance) > 0.5


def test_different_seeds_differ():
    a = fuzzyftc.simulate(fuzzyftc.load_scenario("paper-case1", {**SHORT, "seed": 1}))
    b = fuzzyftc.simulate(fuzzyftc.load_scenario("paper-case1", {**SHORT, "seed": 2}))
    assert not np.array_equal(a.disturbance, b.disturbance)
    assert not np.array_equal(a.x, b.x)
    assert np.max(np.abs(a.x - b.x)) > 1e-6
    # same initial state, so the first sample agrees
    assert np.array_equal(a.x[0], b.x[0])


def test_disturbance_statistics_follow_the_seeded_generator():
    """A6: d_i ~ N(0, 1.2) drawn once per sample; seed 1 -> the first spawned stream of SeedSequence(1)."""
    r = fuzzyftc.simulate(fuzzyftc.load_scenario("paper-case1", {"sim.T": 20.0}))
    d = r.disturbance
    assert d.shape == (2001, 2)
    assert abs(np.var(d) - 1.2) < 0.1 * 1.2
    assert abs(np.mean(d)) < 4 * math.sqrt(1.2 / d.size)
    rng = np.random.default_rng(np.random.SeedSequence(1).spawn(3)[0])
    np.testing.assert_array_equal(d, np.sqrt(1.2) * rng.standard_normal((2001, 2)))


def test_dump_reload_reruns_bit_identically(tmp_path):
    sc = fuzzyftc.load_scenario("paper-case3", {**SHORT, "seed": 11, "faults.0.start": 0.5})
    first = fuzzyftc.simulate(sc)
    path = tmp_path / "dumped.toml"
    path.write_text(fuzzyftc.dump_scenario(sc), "utf-8")
    reloaded = fuzzyftc.load_scenario(path)
    assert fuzzyftc.dump_scenario(reloaded) == fuzzyftc.dump_scenario(sc)
    second = fuzzyftc.simulate(reloaded)
    arrays_equal(first, second)
    assert first.metrics() == second.metrics()


def test_runs_do_not_leak_state():
    """A run in between (other plant, other faults) does not change a rerun."""
    a = fuzzyftc.simulate(fuzzyftc.load_scenario("paper-case2", SHORT))
    fuzzyftc.simulate(fuzzyftc.load_scenario("paper-case3", {**SHORT, "faults.0.start": 0.1}))
    b = fuzzyftc.simulate(fuzzyftc.load_scenario("paper-case2", SHORT))
    arrays_equal(a, b)


# --------------------------------------------------------------------------------------------
# divergence detection
# --------------------------------------------------------------------------------------------

@fuzzyftc.plant_dynamics(cache=False)
def cubic_blow_up(t, x, u, params, out):
    # y'' = c y^3 + u: escapes to infinity in finite time from y(0) = 1
    out[0] = params[0] * x[0] * x[0] * x[0] + u[0]


UNSTABLE = fuzzyftc.register_plant(
    fuzzyftc.Plant(name="test-determinism-cubic", orders=(2,), dynamics=cubic_blow_up,
                   defaults={"c": 1e3}, x0=(1.0, 0.0)),
    replace=True,
)


def unstable_scenario(bound):
    return validate_scenario({
        "plant": {"name": UNSTABLE.name},
        "disturbance": {"kind": "none"},
        "sim": {"T": 2.0, "dt": 0.01, "divergence_bound": bound},
    })


def check_truncated(r):
    assert r.diverged
    assert r.diverged_at is not None and math.isfinite(r.diverged_at)
    n = r.t.size
    assert 0 < n < int(round(r.scenario.sim.T / r.scenario.sim.dt)) + 1
    assert r.diverged_at == pytest.approx(n * r.scenario.sim.dt, abs=1e-12)
    for name in LOG_FIELDS + ("t", "yd", "disturbance") + tuple(r.signals):
        arr = getattr(r, name)
        assert arr.shape[0] == n, name
        assert np.all(np.isfinite(arr)), name
    m = r.metrics()
    assert m["bounded"] is False
    assert m["diverged_at"] == r.diverged_at
    assert m["samples"] == n


def test_bound_divergence_on_paper_case3():
    """divergence_bound = 0.6 on paper-case3: stopped at the first sample beyond the bound."""
    bounded = fuzzyftc.simulate(fuzzyftc.load_scenario("paper-case3", SHORT))
    assert not bounded.diverged and bounded.metrics()["bounded"] is True
    r = fuzzyftc.simulate(fuzzyftc.load_scenario("paper-case3", {**SHORT, "sim.divergence_bound": 0.6}))
    check_truncated(r)
    # independently: the first sample of the unbounded run with a state beyond 0.6
    beyond = np.flatnonzero(np.any(np.abs(bounded.x) > 0.6, axis=1))
    assert beyond.size and beyond[0] > 0
    k = beyond[0]
    assert r.diverged_at == pytest.approx(bounded.t[k], abs=1e-12)
    assert r.t.size == k
    # and everything before it is the same run, bit for bit
    np.testing.assert_array_equal(r.x, bounded.x[:k])
    np.testing.assert_array_equal(r.u, bounded.u[:k])
    assert np.all(np.abs(r.x) <= 0.6)
    # the fault (5 s) is after this horizon: there is nothing to recover from, so it is undefined
    assert all(v["recovery_time"] is None and v["recovered"] is None for v in r.metrics()["outputs"].values())


def test_bound_divergence_unstable_user_plant():
    r = fuzzyftc.simulate(unstable_scenario(1e3))
    check_truncated(r)
    assert np.all(np.abs(r.x) <= 1e3)


def test_non_finite_divergence_unstable_user_plant():
    """With a bound of 1e300 the cubic plant overflows: detected as non-finite, no nan returned."""
    with np.errstate(all="ignore"):
        r = fuzzyftc.simulate(unstable_scenario(1e300))
    check_truncated(r)
    assert np.max(np.abs(r.x)) < 1e300
    # the same run with the usual bound stops no later
    assert fuzzyftc.simulate(unstable_scenario(1e3)).diverged_at <= r.diverged_at


def test_huge_lyapunov_gain_diverges():
    """controller.Q = 1e4 makes P B and the adaptive gain huge: the loop blows up, and is caught."""
    with np.errstate(all="ignore"):
        r = fuzzyftc.simulate(fuzzyftc.load_scenario("paper-case1", {**SHORT, "controller.Q": 1e4}))
    check_truncated(r)


def test_division_by_zero_in_fault_is_reported_as_divergence():
    """A fault expression that divides by zero at run time (ubar = 1/(t - 0.5) at t = 0.5) gives a
    non-finite applied input, which SPEC 5 wants detected and reported with its time.

    Documents a bug: the compiled expression evaluator (faults/expressions.py, evaluate_program,
    Numba's default error_model="python") raises ZeroDivisionError out of simulate() instead.
    """
    sc = fuzzyftc.load_scenario("paper-case3", {
        **SHORT, "disturbance.kind": "none", "faults.2.ubar": "1/(t - 0.5)", "faults.2.start": 0.0})
    r = fuzzyftc.simulate(sc)
    check_truncated(r)
    assert r.diverged_at <= 0.5 + 1e-12


def test_a_run_can_be_watched_and_cancelled_from_another_thread():
    import threading
    import time

    scenario = fuzzyftc.load_scenario("paper-case3", {"sim.T": 400.0})
    control = fuzzyftc.RunControl()
    fuzzyftc.simulate(fuzzyftc.load_scenario("paper-case3", {"sim.T": 0.1}))  # compiled before timing
    results = []
    thread = threading.Thread(target=lambda: results.append(fuzzyftc.simulate(scenario, control=control)))
    thread.start()
    while control.progress == 0.0 and thread.is_alive():
        time.sleep(0.005)
    control.cancel()
    thread.join(timeout=30)
    assert not thread.is_alive()
    r = results[0]
    assert r.outcome == "cancelled" and not r.diverged and r.diverged_at is None
    assert 0 < r.samples < 40001 and r.t.size == r.samples
    assert np.all(np.isfinite(r.x))
    done = fuzzyftc.simulate(fuzzyftc.load_scenario("paper-case3", {"sim.T": 1.0}))
    assert done.outcome == "completed"

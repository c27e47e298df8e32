"""The benchmarks' baselines compute the same closed loop, and the benchmark scripts run."""

import json
import os
import subprocess
import sys
from pathlib import Path

import numpy as np

import fuzzyftc

BENCHMARKS = Path(__file__).parent.parent / "benchmarks"
sys.path.insert(0, str(BENCHMARKS))

import numpy_loop  # noqa: E402
import python_control_loop  # noqa: E402


def test_numpy_loop_gives_the_same_trajectory_as_the_kernel():
    for case in ("paper-case1", "paper-case3"):
        t, x, u, ua = numpy_loop.simulate_preset(case)
        result = fuzzyftc.simulate(fuzzyftc.load_scenario(case))
        assert t.shape == result.t.shape
        assert np.max(np.abs(x - result.x)) <= 1e-6, case  # the target of the speed benchmark
        assert np.max(np.abs(ua - result.ua)) <= 1e-5, case


def test_python_control_baseline_simulates_the_same_loop():
    response = python_control_loop.simulate_preset("paper-case3", T=0.3)
    result = fuzzyftc.simulate(fuzzyftc.load_scenario("paper-case3", {"sim.T": 0.3}))
    # an adaptive RK45 at python-control's default tolerances against fixed-step RK4 of the
    # switching (sign) law: close, not equal (measured: 2.5e-3 rad on the angles, 2.2e-2 rad/s)
    difference = np.max(np.abs(np.asarray(response.states[:4]).T - result.x), axis=0)
    assert np.all(difference[[0, 2]] < 1e-2) and np.all(difference[[1, 3]] < 1e-1), difference


def test_benchmark_scripts_run_quick(tmp_path):
    env = {**os.environ, "FUZZYFTC_BENCHMARK_RESULTS": str(tmp_path)}  # never into the source tree
    res = subprocess.run([sys.executable, str(BENCHMARKS / "run_all.py"), "--quick"], capture_output=True,
                         text=True, timeout=600, env=env)
    assert res.returncode == 0, res.stderr[-2000:]
    for name in ("single_run_quick", "batch_throughput_quick", "cost_growth_quick", "controllers_quick",
                 "campaign_throughput_quick"):
        data = json.loads((tmp_path / f"{name}.json").read_text())
        assert data
    controllers = json.loads((tmp_path / "controllers_quick.json").read_text())
    assert {row["kind"] for row in controllers["controllers"]} == {"daffttc", "adaptive-fuzzy", "pid", "smc",
                                                                   "computed-torque"}
    assert all(row["ms_per_run"] > 0 for row in controllers["controllers"])
    assert 0.3 < controllers["daffttc_against_baseline"]["ratio"] < 3  # both loops ran the same case
    single = json.loads((tmp_path / "single_run_quick.json").read_text())
    assert single["numpy_max_state_difference"] <= 1e-6
    assert single["speedup_vs_numpy"] > 1 and single["flops_per_step"] > 0
    campaign = json.loads((tmp_path / "campaign_throughput_quick.json").read_text())
    assert [row["runs"] for row in campaign["rows"]] == [400, 400, 200, 200, 200]
    assert all(row["runs_per_second"] > 0 for row in campaign["rows"]) and campaign["throughput_ratio"] > 0

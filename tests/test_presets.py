"""The paper presets against stored reference metrics, and the resolved-scenario round trip."""

import json
import math
from pathlib import Path

import numpy as np
import pytest

import fuzzyftc
from fuzzyftc.metrics import to_json_ready

REFERENCE = json.loads((Path(__file__).parent / "reference" / "paper_metrics.json").read_text())
# The runs are deterministic; across machines only libm and compiler rounding differ. A 1e-13
# perturbation of x0 moves these metrics by ~1e-12 relative (the loop is not chaotic at these
# gains), so 1e-6 relative leaves ample room for rounding and none for a change of the model.
RTOL = 1e-6


def _compare(measured, reference, path=""):
    if isinstance(reference, dict):
        assert set(measured) == set(reference), path
        for key in reference:
            _compare(measured[key], reference[key], f"{path}.{key}")
    elif isinstance(reference, float):
        assert measured is not None, path
        assert math.isclose(measured, reference, rel_tol=RTOL, abs_tol=1e-12), (path, measured, reference)
    else:
        assert measured == reference, (path, measured, reference)


@pytest.mark.parametrize("case", ["paper-case1", "paper-case2", "paper-case3"])
def test_paper_preset_matches_reference_metrics(case):
    result = fuzzyftc.simulate(fuzzyftc.load_scenario(case))
    _compare(to_json_ready(result.metrics()), REFERENCE[case], case)


def test_presets_listed_and_faithful_to_table3():
    assert fuzzyftc.preset_names() == ["paper-case1", "paper-case2", "paper-case3"]
    for case in fuzzyftc.preset_names():
        sc = fuzzyftc.load_scenario(case)
        c = sc.controller
        # A3: Table 3 values are not changed by the K, Q study
        assert (c.gamma, c.delta0, c.eta, c.eps_hat0, c.sigma0, c.theta0) == (2.0, 1.5, 1.5, 0.0, 1.5, 0.0)
        assert c.robust_term == "sign"
        assert sc.sim.T == 20.0 and sc.sim.dt == 0.01 and sc.sim.mode == "continuous"
        assert np.allclose([float(fuzzyftc.faults.compile_expression(v, {})(np.zeros(1))) for v in sc.plant.x0],
                           [math.pi / 6, 0, math.pi / 6, 0], atol=1e-15)


def test_case_faults_follow_tables_5_and_6():
    case2 = fuzzyftc.load_scenario("paper-case2")
    assert [(f.kind, f.target, f.start) for f in case2.faults] == [
        ("bias", "all", 5.0), ("drift", "all", 5.0), ("loss_of_accuracy", "all", 5.0),
        ("loss_of_effectiveness", "all", 5.0)]
    assert (case2.faults[0].value, case2.faults[1].rate, case2.faults[3].rho) == (1.0, 0.7, 0.87)
    case3 = fuzzyftc.load_scenario("paper-case3")
    assert case3.faults[0].value == 3.0
    assert case3.faults[2].ubar == "(4 + x11)*cos(2*t) - (2 + x12)*sin(2*t)"
    assert case3.faults[3].rho == "(3 + tanh(-t + 50*x21)/10)/4"
    assert fuzzyftc.load_scenario("paper-case1").faults == []


def test_resolved_scenario_reruns_identically(tmp_path):
    sc = fuzzyftc.load_scenario("paper-case3", {"sim.T": 3.0})
    path = tmp_path / "resolved.toml"
    path.write_text(fuzzyftc.dump_scenario(sc))
    again = fuzzyftc.load_scenario(path)
    assert again == sc
    a, b = fuzzyftc.simulate(sc), fuzzyftc.simulate(again)
    for name in ("x", "u", "ua", "uf", "eps_hat", "sigma", "theta_norm"):
        assert np.array_equal(getattr(a, name), getattr(b, name)), name


def test_to_pandas_has_one_row_per_sample_and_named_columns():
    result = fuzzyftc.simulate(fuzzyftc.load_scenario("paper-case2", {"sim.T": 1.0}))
    frame = result.to_pandas()
    assert len(frame) == 101
    for col in ("t", "x11", "x12", "x21", "x22", "yd1", "yd2", "u1", "u2", "ua1", "ua2", "uf1", "eps_hat1",
                "sigma2", "s1", "theta_norm2", "e1", "d2"):
        assert col in frame.columns, col
    assert np.allclose(frame["yd1"], np.sin(frame["t"]), atol=1e-15)
    assert np.allclose(frame["e1"], frame["yd1"] - frame["x11"], atol=1e-15)

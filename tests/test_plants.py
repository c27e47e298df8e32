"""Built-in plants against their equations, written out again here, and the plant registry."""

import math

import numpy as np
import pytest

import fuzzyftc
from fuzzyftc.plants import SINGLE_PENDULUM, TWO_PENDULUMS


def eq38(x, u, spring_divisor, m=(2.0, 2.5), j=(0.5, 0.625), k=100.0, r=0.5, b=0.4, l=0.5, g=9.81):
    """Eq. (38) with Table 4's values, term by term."""
    out = []
    for i, other in ((0, 2), (2, 0)):
        mi, ji = m[i // 2], j[i // 2]
        out.append((mi * g * r / ji - k * r**2 / (spring_divisor * ji)) * math.sin(x[i])
                   + k * r / (2 * ji) * (l - b) + k * r**2 / (4 * ji) * math.sin(x[other]) + u[i // 2] / ji)
    return np.array(out)


@pytest.mark.parametrize("form,divisor", [("paper", 1.0), ("spooner-passino", 4.0)])
def test_two_pendulums_is_eq38(form, divisor):
    rng = np.random.default_rng(3)
    params = TWO_PENDULUMS.pack_params({"spring_form": form})
    out = np.zeros(2)
    for _ in range(50):
        x, u = rng.uniform(-3, 3, 4), rng.uniform(-20, 20, 2)
        TWO_PENDULUMS.dynamics(0.0, x, u, params, out)
        assert np.allclose(out, eq38(x, u, divisor), rtol=1e-14, atol=1e-13)


def test_paper_coefficients_by_hand():
    # at x = 0, u = 0 only the spring offset k r (l - b) / (2 j_i) remains: 5 and 4 rad/s^2
    out = np.zeros(2)
    TWO_PENDULUMS.dynamics(0.0, np.zeros(4), np.zeros(2), TWO_PENDULUMS.pack_params({}), out)
    assert np.allclose(out, [5.0, 4.0], rtol=1e-15)
    # the sin(x11) coefficient of eq. (38) as written: m1 g r / j1 - k r^2 / j1 = 19.62 - 50
    x = np.array([math.pi / 2, 0.0, 0.0, 0.0])
    TWO_PENDULUMS.dynamics(0.0, x, np.zeros(2), TWO_PENDULUMS.pack_params({}), out)
    assert math.isclose(out[0] - 5.0, 19.62 - 50.0, rel_tol=1e-13)


def test_single_pendulum_formula_and_nonaffine_input():
    params = SINGLE_PENDULUM.pack_params({})
    out = np.zeros(1)
    for x1, x2, u in ((0.3, -1.0, 2.0), (-1.2, 0.5, 80.0), (2.0, 0.0, -500.0)):
        SINGLE_PENDULUM.dynamics(0.0, np.array([x1, x2]), np.array([u]), params, out)
        expected = 9.81 * math.sin(x1) - 0.1 * x2 + 30.0 * math.tanh(u / 30.0)
        assert math.isclose(out[0], expected, rel_tol=1e-14)
    # the input saturates: the plant is nonaffine in u
    SINGLE_PENDULUM.dynamics(0.0, np.zeros(2), np.array([1e6]), params, out)
    assert math.isclose(out[0], 30.0, rel_tol=1e-12)


def test_single_pendulum_scenario_runs_closed_loop():
    from fuzzyftc.scenarios import validate_scenario

    sc = validate_scenario({"plant": {"name": "single-pendulum"}, "fuzzy": {"centers": [-2.0, 0.0, 2.0]},
                            "controller": {"robust_term": "tanh"}, "sim": {"T": 5.0},
                            "faults": [{"kind": "stuck", "target": "u1", "start": 10.0}]})
    assert sc.fuzzy.states == ["x11", "x12"] and sc.controller.K == [0.5625, 1.5]
    result = fuzzyftc.simulate(sc)
    assert not result.diverged and result.x.shape == (501, 2)
    assert result.metrics()["outputs"]["y1"]["rmse"] < 0.5


def test_registry_and_plant_validation():
    assert {"two-pendulums", "single-pendulum"} <= set(fuzzyftc.plant_names())
    with pytest.raises(ValueError, match="already registered"):
        fuzzyftc.register_plant(fuzzyftc.Plant("two-pendulums", (2, 2), TWO_PENDULUMS.dynamics))
    with pytest.raises(ValueError, match="orders"):
        fuzzyftc.Plant("bad", (0,), TWO_PENDULUMS.dynamics)
    with pytest.raises(ValueError, match="state names"):
        fuzzyftc.Plant("bad", (2,), TWO_PENDULUMS.dynamics, state_names=("a",))
    with pytest.raises(fuzzyftc.ScenarioError, match="unknown plant"):
        fuzzyftc.load_scenario("paper-case1", {"plant.name": "cartpole"})
    plant = fuzzyftc.get_plant("two-pendulums")
    assert plant.state_names == ("x11", "x12", "x21", "x22") and plant.offsets == (0, 2)

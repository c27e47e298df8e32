"""Actuator faults (Table 1, eq. 3, A7-A9) and sensor faults (A10) through fuzzyftc.simulate.

The logged applied input at sample k is the faulty input evaluated at (t_k, x_k) with the logged
command u_k, so every primitive is checked against its formula computed here with NumPy from the
logs. Runs are short (T = 2 s) on the paper plant, without disturbance.
"""

import copy
import math
import tomllib
from importlib import resources

import numpy as np
import pytest
import tomli_w
from scipy.linalg import solve_continuous_lyapunov

import fuzzyftc

TOL = dict(rtol=1e-12, atol=1e-12)
PRESET = tomllib.loads(
    (resources.files("fuzzyftc.scenarios") / "presets" / "paper-case1.toml").read_text("utf-8"))


def scenario_file(tmp_path, faults=(), sensor_faults=(), sim=None, name="scenario", **sections):
    """A scenario file copied from the paper-case1 preset, with the given fault tables."""
    raw = copy.deepcopy(PRESET)
    raw["disturbance"] = {"kind": "none"}
    raw["sim"].update({"T": 2.0, "dt": 0.01})
    raw["sim"].update(sim or {})
    for key, value in sections.items():
        raw.setdefault(key, {}).update(value)
    if faults:
        raw["faults"] = [dict(f) for f in faults]
    if sensor_faults:
        raw["sensor_faults"] = [dict(f) for f in sensor_faults]
    path = tmp_path / f"{name}.toml"
    path.write_text(tomli_w.dumps(raw), "utf-8")
    return path


def run(tmp_path, faults=(), sensor_faults=(), sim=None, seed=None, **sections):
    path = scenario_file(tmp_path, faults, sensor_faults, sim, **sections)
    overrides = {} if seed is None else {"seed": seed}
    result = fuzzyftc.simulate(fuzzyftc.load_scenario(path, overrides))
    assert not result.diverged
    assert np.all(np.isfinite(result.x)) and np.all(np.isfinite(result.ua))
    return result


def active(result, start, end=math.inf):
    return (result.t >= start) & (result.t < end)


def assert_untouched_outside(result, mask, columns=(0, 1)):
    for i in columns:
        np.testing.assert_array_equal(result.ua[~mask, i], result.u[~mask, i])


# --------------------------------------------------------------------------------------------
# actuator fault primitives
# --------------------------------------------------------------------------------------------

def test_no_fault_applied_equals_commanded(tmp_path):
    r = run(tmp_path)
    np.testing.assert_array_equal(r.ua, r.u)
    assert r.t.size == 201 and r.t[-1] == pytest.approx(2.0, abs=1e-12)


def test_bias(tmp_path):
    r = run(tmp_path, [{"kind": "bias", "target": "all", "start": 0.5, "value": 2.0}])
    on = active(r, 0.5)
    assert on.sum() == 151  # t_50 = 0.5 is the first active sample
    np.testing.assert_allclose(r.ua[on], r.u[on] + 2.0, **TOL)
    assert_untouched_outside(r, on)


def test_drift_absolute_time(tmp_path):
    """A8 default: ubar = rate * t from the onset (a step of rate * T_f at the onset)."""
    r = run(tmp_path, [{"kind": "drift", "target": "all", "start": 0.5, "rate": 0.7, "origin": "absolute"}])
    on = active(r, 0.5)
    np.testing.assert_allclose(r.ua[on], r.u[on] + 0.7 * r.t[on, None], **TOL)
    assert_untouched_outside(r, on)
    k0 = np.flatnonzero(on)[0]
    assert r.ua[k0, 0] - r.u[k0, 0] == pytest.approx(0.35, abs=1e-12)


def test_drift_from_onset(tmp_path):
    """A8 alternative: ubar = rate * (t - start), continuous at the onset."""
    r = run(tmp_path, [{"kind": "drift", "target": "all", "start": 0.5, "rate": 0.7, "origin": "onset"}])
    on = active(r, 0.5)
    np.testing.assert_allclose(r.ua[on], r.u[on] + 0.7 * (r.t[on, None] - 0.5), **TOL)
    assert_untouched_outside(r, on)
    k0 = np.flatnonzero(on)[0]
    assert abs(r.ua[k0, 0] - r.u[k0, 0]) <= 1e-12


def test_loss_of_accuracy_state_dependent(tmp_path):
    """Table 6: ubar = (4 + x11) cos 2t - (2 + x12) sin 2t, with the true states."""
    expr = "(4 + x11)*cos(2*t) - (2 + x12)*sin(2*t)"
    r = run(tmp_path, [{"kind": "loss_of_accuracy", "target": "all", "start": 0.5, "ubar": expr}])
    on = active(r, 0.5)
    t, x11, x12 = r.t[on], r.x[on, 0], r.x[on, 1]
    ubar = (4 + x11) * np.cos(2 * t) - (2 + x12) * np.sin(2 * t)
    np.testing.assert_allclose(r.ua[on], r.u[on] + ubar[:, None], **TOL)
    assert_untouched_outside(r, on)
    assert np.max(np.abs(ubar)) > 1.0  # the fault is not a no-op


def test_loss_of_effectiveness_number(tmp_path):
    """A7 default: rho = 0.87 is the effectiveness that remains."""
    r = run(tmp_path, [{"kind": "loss_of_effectiveness", "target": "all", "start": 0.5, "rho": 0.87}])
    on = active(r, 0.5)
    np.testing.assert_allclose(r.ua[on], 0.87 * r.u[on], **TOL)
    assert_untouched_outside(r, on)
    assert np.max(np.abs(r.u[on])) > 0.1


LOE_EXPRESSIONS = {
    # Table 6 (saturated at 0.775 on this short run: 50 x21 >> t)
    "(3 + tanh(-t + 50*x21)/10)/4": lambda t, x: (3 + np.tanh(-t + 50 * x[:, 2]) / 10) / 4,
    # one that really varies with time and state
    "0.6 + 0.3*cos(4*t)*exp(-x12**2)": lambda t, x: 0.6 + 0.3 * np.cos(4 * t) * np.exp(-x[:, 1] ** 2),
}


@pytest.mark.parametrize("expr", list(LOE_EXPRESSIONS))
def test_loss_of_effectiveness_expression(tmp_path, expr):
    r = run(tmp_path, [{"kind": "loss_of_effectiveness", "target": "all", "start": 0.5, "rho": expr}])
    on = active(r, 0.5)
    rho = LOE_EXPRESSIONS[expr](r.t[on], r.x[on])
    np.testing.assert_allclose(r.ua[on], rho[:, None] * r.u[on], **TOL)
    assert_untouched_outside(r, on)
    assert np.max(np.abs(r.ua[on] - r.u[on])) > 0.1


def test_total_loss(tmp_path):
    r = run(tmp_path, [{"kind": "total_loss", "target": "all", "start": 0.5}])
    on = active(r, 0.5)
    assert np.all(r.ua[on] == 0.0)
    assert np.max(np.abs(r.u[on])) > 0.1
    assert_untouched_outside(r, on)


@pytest.mark.parametrize("start, latch_time", [(0.5, 0.5), (0.505, 0.51), (0.0, 0.0)])
def test_stuck_latches_at_first_sample(tmp_path, start, latch_time):
    r = run(tmp_path, [{"kind": "stuck", "target": "all", "start": start}])
    k0 = int(round(latch_time / 0.01))
    assert r.t[k0] >= start and (k0 == 0 or r.t[k0 - 1] < start)
    held = r.ua[k0:]
    np.testing.assert_array_equal(held, np.broadcast_to(r.u[k0], held.shape))
    np.testing.assert_array_equal(r.ua[:k0], r.u[:k0])
    assert np.max(np.abs(r.u[k0:] - r.u[k0])) > 0.1  # the command moved, the actuator did not


def test_generic_rho_and_ubar(tmp_path):
    """Table 1 in general: u^f = rho(x, t) u + ubar(x, t), expressions of t, states and inputs."""
    fault = {"kind": "generic", "target": "all", "start": 0.3,
             "rho": "0.6 + 0.3*sin(3*t) * cos(x12)", "ubar": "0.2*u2 - x[1] + step(t - 1)"}
    r = run(tmp_path, [fault])
    on = active(r, 0.3)
    t = r.t[on]
    rho = 0.6 + 0.3 * np.sin(3 * t) * np.cos(r.x[on, 1])
    ubar = 0.2 * r.u[on, 1] - r.x[on, 1] + (t - 1 >= 0)
    np.testing.assert_allclose(r.ua[on], rho[:, None] * r.u[on] + ubar[:, None], **TOL)
    assert_untouched_outside(r, on)


def test_generic_rho_only_and_ubar_only(tmp_path):
    r = run(tmp_path, [{"kind": "generic", "target": "u1", "start": 0.2, "rho": 1.5},
                       {"kind": "generic", "target": "u2", "start": 0.4, "ubar": "-x21"}])
    on1, on2 = active(r, 0.2), active(r, 0.4)
    np.testing.assert_allclose(r.ua[on1, 0], 1.5 * r.u[on1, 0], **TOL)
    np.testing.assert_allclose(r.ua[on2, 1], r.u[on2, 1] - r.x[on2, 2], **TOL)
    np.testing.assert_array_equal(r.ua[~on1, 0], r.u[~on1, 0])
    np.testing.assert_array_equal(r.ua[~on2, 1], r.u[~on2, 1])


@pytest.mark.parametrize("fault", [
    {"kind": "bias", "value": -1.5},
    {"kind": "loss_of_effectiveness", "rho": 0.4},
    {"kind": "total_loss"},
    {"kind": "stuck"},
    {"kind": "drift", "rate": 2.0, "origin": "onset"},
])
def test_end_time(tmp_path, fault):
    """Active for start <= t < end only: after the end the actuator is healthy again."""
    r = run(tmp_path, [{**fault, "target": "all", "start": 0.5, "end": 1.2}])
    on = active(r, 0.5, 1.2)
    assert on.sum() == 70 and not on[120] and on[119]
    np.testing.assert_array_equal(r.ua[~on], r.u[~on])
    assert np.max(np.abs(r.ua[on] - r.u[on])) > 1e-3  # it did something while active


def test_single_target(tmp_path):
    """target = "u1": actuator 2 is unaffected, bit for bit."""
    r = run(tmp_path, [{"kind": "bias", "target": "u1", "start": 0.5, "value": 2.0},
                       {"kind": "loss_of_effectiveness", "target": "u1", "start": 0.5, "rho": 0.5}])
    on = active(r, 0.5)
    np.testing.assert_allclose(r.ua[on, 0], 0.5 * r.u[on, 0] + 2.0, **TOL)
    np.testing.assert_array_equal(r.ua[:, 1], r.u[:, 1])
    np.testing.assert_array_equal(r.ua[~on, 0], r.u[~on, 0])


def test_stuck_single_target(tmp_path):
    r = run(tmp_path, [{"kind": "stuck", "target": "u2", "start": 1.0}])
    np.testing.assert_array_equal(r.ua[:, 0], r.u[:, 0])
    np.testing.assert_array_equal(r.ua[100:, 1], np.full(101, r.u[100, 1]))


def test_composition_products_and_sums(tmp_path):
    """A9: faults active together compose as rho = prod rho_k, ubar = sum ubar_k."""
    faults = [
        {"kind": "loss_of_effectiveness", "target": "all", "start": 0.5, "rho": 0.8},
        {"kind": "bias", "target": "all", "start": 0.5, "value": 1.0},
        {"kind": "loss_of_effectiveness", "target": "u1", "start": 1.0, "rho": "0.5 + 0.25*cos(t)"},
        {"kind": "drift", "target": "u2", "start": 0.7, "rate": 0.3, "origin": "absolute"},
        {"kind": "bias", "target": "u2", "start": 0.2, "end": 1.5, "value": -0.25},
        {"kind": "generic", "target": "all", "start": 1.3, "rho": 0.9, "ubar": "x11 - x22"},
    ]
    r = run(tmp_path, faults)
    t, x = r.t, r.x
    on = lambda s, e=math.inf: ((t >= s) & (t < e)).astype(float)  # noqa: E731
    rho1 = (1 + on(0.5) * (0.8 - 1)) * (1 + on(1.0) * (0.5 + 0.25 * np.cos(t) - 1)) * (1 + on(1.3) * (0.9 - 1))
    rho2 = (1 + on(0.5) * (0.8 - 1)) * (1 + on(1.3) * (0.9 - 1))
    ubar_common = on(0.5) * 1.0 + on(1.3) * (x[:, 0] - x[:, 3])
    ubar1 = ubar_common
    ubar2 = ubar_common + on(0.7) * 0.3 * t + on(0.2, 1.5) * -0.25
    np.testing.assert_allclose(r.ua[:, 0], rho1 * r.u[:, 0] + ubar1, **TOL)
    np.testing.assert_allclose(r.ua[:, 1], rho2 * r.u[:, 1] + ubar2, **TOL)


def test_stuck_composes_with_bias(tmp_path):
    """Stuck is rho = 0, ubar = latched command; other active faults still add their ubar."""
    r = run(tmp_path, [{"kind": "stuck", "target": "all", "start": 0.5},
                       {"kind": "bias", "target": "all", "start": 0.8, "value": 0.5}])
    np.testing.assert_array_equal(r.ua[50:80], np.broadcast_to(r.u[50], (30, 2)))
    np.testing.assert_allclose(r.ua[80:], np.broadcast_to(r.u[50] + 0.5, (121, 2)), **TOL)


def test_paper_case3_composition_a9(tmp_path):
    """Table 6 on both actuators (A9): u^f = rho u + (3 + 0.7 t + accuracy), here from 0.5 s."""
    overrides = {"sim.T": 2.0, "disturbance.kind": "none",
                 **{f"faults.{i}.start": 0.5 for i in range(4)}}
    r = fuzzyftc.simulate(fuzzyftc.load_scenario("paper-case3", overrides))
    assert not r.diverged
    on = active(r, 0.5)
    t, x = r.t[on], r.x[on]
    rho = (3 + np.tanh(-t + 50 * x[:, 2]) / 10) / 4
    ubar = 3.0 + 0.7 * t + (4 + x[:, 0]) * np.cos(2 * t) - (2 + x[:, 1]) * np.sin(2 * t)
    np.testing.assert_allclose(r.ua[on], rho[:, None] * r.u[on] + ubar[:, None], **TOL)
    assert_untouched_outside(r, on)


def test_paper_case2_value_override(tmp_path):
    """Overrides reach the fault tables: faults.0.value (bias) = 2, everything from 0.5 s."""
    overrides = {"sim.T": 1.0, "disturbance.kind": "none", "faults.0.value": 2.0,
                 **{f"faults.{i}.start": 0.5 for i in range(4)}}
    r = fuzzyftc.simulate(fuzzyftc.load_scenario("paper-case2", overrides))
    on = active(r, 0.5)
    t = r.t[on]
    ubar = 2.0 + 0.7 * t + np.sin(t) + 0.7 * np.cos(t)
    np.testing.assert_allclose(r.ua[on], 0.87 * r.u[on] + ubar[:, None], **TOL)


def _two_pendulums(x, ua):
    """Eq. (38), Table 4, written out again (spring_form = "paper")."""
    m, j, g, k, rr, b, l_ = (2.0, 2.5), (0.5, 0.625), 9.81, 100.0, 0.5, 0.4, 0.5
    out = np.empty(4)
    for i, other in ((0, 1), (1, 0)):
        out[2 * i] = x[2 * i + 1]
        out[2 * i + 1] = ((m[i] * g * rr / j[i] - k * rr**2 / j[i]) * np.sin(x[2 * i])
                          + k * rr * (l_ - b) / (2 * j[i]) + k * rr**2 / (4 * j[i]) * np.sin(x[2 * other])
                          + ua[i] / j[i])
    return out


def test_plant_receives_applied_input(tmp_path):
    """Sampled mode, constant faults active from t = 0: u is held over each period, so ua is too,
    and one RK4 step of eq. (38) fed the logged ua (not u) from x_k must land on x_(k+1)."""
    r = run(tmp_path, [{"kind": "bias", "target": "all", "start": 0.0, "value": 2.0},
                       {"kind": "loss_of_effectiveness", "target": "u2", "start": 0.0, "rho": 0.6}],
            sim={"mode": "sampled", "substeps": 1})
    h = 0.01
    worst_ua = worst_u = 0.0
    for kk in range(r.t.size - 1):
        for inp, which in ((r.ua[kk], "ua"), (r.u[kk], "u")):
            x = r.x[kk]
            k1 = _two_pendulums(x, inp)
            k2 = _two_pendulums(x + h / 2 * k1, inp)
            k3 = _two_pendulums(x + h / 2 * k2, inp)
            k4 = _two_pendulums(x + h * k3, inp)
            err = np.max(np.abs(x + h / 6 * (k1 + 2 * k2 + 2 * k3 + k4) - r.x[kk + 1]))
            if which == "ua":
                worst_ua = max(worst_ua, err)
            else:
                worst_u = max(worst_u, err)
    assert worst_ua < 1e-12
    assert worst_u > 1e-4  # feeding the commanded input instead would not reproduce the run


# --------------------------------------------------------------------------------------------
# sensor faults (A10)
# --------------------------------------------------------------------------------------------

def test_sensor_bias_drift_gain_stuck(tmp_path):
    sensor = [
        {"kind": "bias", "target": "x11", "start": 0.5, "value": 0.1},
        {"kind": "drift", "target": "x12", "start": 0.5, "end": 1.5, "value": 0.2},
        {"kind": "gain", "target": "x21", "start": 0.25, "value": 0.8},
        {"kind": "stuck", "target": "x22", "start": 0.505},
    ]
    r = run(tmp_path, sensor_faults=sensor)
    t, x, z = r.t, r.x, r.z
    on = active(r, 0.5)
    np.testing.assert_allclose(z[on, 0], x[on, 0] + 0.1, **TOL)
    np.testing.assert_array_equal(z[~on, 0], x[~on, 0])
    on = active(r, 0.5, 1.5)
    np.testing.assert_allclose(z[on, 1], x[on, 1] + 0.2 * (t[on] - 0.5), **TOL)
    np.testing.assert_array_equal(z[~on, 1], x[~on, 1])
    on = active(r, 0.25)
    np.testing.assert_allclose(z[on, 2], 0.8 * x[on, 2], **TOL)
    np.testing.assert_array_equal(z[~on, 2], x[~on, 2])
    np.testing.assert_array_equal(z[51:, 3], np.full(150, x[51, 3]))  # latched at t = 0.51
    np.testing.assert_array_equal(z[:51, 3], x[:51, 3])
    assert np.ptp(x[51:, 3]) > 0.1


def test_sensor_faults_apply_in_order(tmp_path):
    """Faults on the same state apply in the order given: bias then gain is (x + b) g."""
    r = run(tmp_path, sensor_faults=[{"kind": "bias", "target": "x11", "start": 0.0, "value": 0.1},
                                     {"kind": "gain", "target": "x11", "start": 0.0, "value": 0.9}])
    np.testing.assert_allclose(r.z[:, 0], (r.x[:, 0] + 0.1) * 0.9, **TOL)
    r = run(tmp_path, sensor_faults=[{"kind": "gain", "target": "x11", "start": 0.0, "value": 0.9},
                                     {"kind": "bias", "target": "x11", "start": 0.0, "value": 0.1}])
    np.testing.assert_allclose(r.z[:, 0], r.x[:, 0] * 0.9 + 0.1, **TOL)


def test_sensor_target_all(tmp_path):
    r = run(tmp_path, sensor_faults=[{"kind": "bias", "target": "all", "start": 1.0, "value": -0.05}])
    on = active(r, 1.0)
    np.testing.assert_allclose(r.z[on], r.x[on] - 0.05, **TOL)
    np.testing.assert_array_equal(r.z[~on], r.x[~on])


def test_controller_uses_measured_state(tmp_path):
    """s = e^T P B (15)-(17) with e = [sin t - z_i1, cos t - z_i2] from the *measured* state;
    P from scipy's Lyapunov solver for the scenario's K and Q (K = [1, 2], Q = I here)."""
    r = run(tmp_path, sensor_faults=[{"kind": "bias", "target": "x11", "start": 0.5, "value": 0.1},
                                     {"kind": "gain", "target": "x22", "start": 0.0, "value": 1.2}],
            controller={"K": [1.0, 2.0], "Q": 1.0})
    A = np.array([[0.0, 1.0], [-1.0, -2.0]])
    P = solve_continuous_lyapunov(A.T, -np.eye(2))
    pb = P[:, 1]
    np.testing.assert_allclose(pb, [0.5, 0.5], rtol=1e-12)
    t, z = r.t, r.z
    s1 = pb[0] * (np.sin(t) - z[:, 0]) + pb[1] * (np.cos(t) - z[:, 1])
    s2 = pb[0] * (np.sin(t) - z[:, 2]) + pb[1] * (np.cos(t) - z[:, 3])
    np.testing.assert_allclose(r.s[:, 0], s1, **TOL)
    np.testing.assert_allclose(r.s[:, 1], s2, **TOL)
    s1_true = pb[0] * (np.sin(t) - r.x[:, 0]) + pb[1] * (np.cos(t) - r.x[:, 1])
    assert np.max(np.abs(r.s[:, 0] - s1_true)) > 0.04


def test_sensor_noise_seeded_and_sized(tmp_path):
    sensor = [{"kind": "noise", "target": "x12", "start": 0.0, "value": 0.05}]
    sim = {"T": 2.0, "dt": 0.001}
    a = run(tmp_path, sensor_faults=sensor, sim=sim, seed=7)
    b = run(tmp_path, sensor_faults=sensor, sim=sim, seed=7)
    c = run(tmp_path, sensor_faults=sensor, sim=sim, seed=8)
    assert a.t.size == 2001
    np.testing.assert_array_equal(a.z, b.z)
    np.testing.assert_array_equal(a.x, b.x)
    noise = a.z[:, 1] - a.x[:, 1]
    assert not np.array_equal(noise, c.z[:, 1] - c.x[:, 1])
    assert abs(np.std(noise) - 0.05) < 0.2 * 0.05
    assert abs(np.mean(noise)) < 4 * 0.05 / np.sqrt(noise.size)
    # only the targeted state is noisy
    for j in (0, 2, 3):
        np.testing.assert_array_equal(a.z[:, j], a.x[:, j])


# --------------------------------------------------------------------------------------------
# causality at the onset
# --------------------------------------------------------------------------------------------

@pytest.mark.parametrize("mode", ["continuous", "sampled"])
@pytest.mark.parametrize("fault", [
    {"kind": "bias", "value": 3.0},
    {"kind": "loss_of_effectiveness", "rho": 0.5},
    {"kind": "stuck"},
], ids=["bias", "loss_of_effectiveness", "stuck"])
def test_actuator_fault_does_not_act_before_its_start(tmp_path, mode, fault):
    """A fault active for t >= 0.5 cannot change the state at t = 0.5: x_k for t_k <= 0.5 must be
    bit-identical to the fault-free run (and so u_k, computed from x_k).

    Documents a bug for bias and loss of effectiveness (stuck passes): the kernel tests the window
    ``start <= ts < end`` at every RK4 stage time ``ts`` (kernel.py, _apply_actuator_faults, called
    for stages 2-4 in closed_loop), so the last stage of the step [0.49, 0.5], at ts = 0.5,
    already sees the fault with RK4 weight 1/6: x(0.5) moves by about dt ubar / (6 j) although
    the fault starts at 0.5. Stuck faults escape because they only latch at stage 1.
    """
    sim = {"mode": mode}
    healthy = run(tmp_path, sim=sim)
    faulty = run(tmp_path, [{**fault, "target": "all", "start": 0.5}], sim=sim)
    k = 50
    assert faulty.t[k] == 0.5
    np.testing.assert_array_equal(faulty.x[: k + 1], healthy.x[: k + 1])
    np.testing.assert_array_equal(faulty.u[: k + 1], healthy.u[: k + 1])
    assert np.max(np.abs(faulty.x[k + 2:] - healthy.x[k + 2:])) > 1e-6  # and then it acts


@pytest.mark.parametrize("mode", ["continuous", "sampled"])
def test_sensor_fault_does_not_act_before_its_start(tmp_path, mode):
    """Same causality for a sensor fault: z at t < 0.5 and x at t <= 0.5 must equal the fault-free
    run. In continuous mode _measure is called at every RK4 stage with the same window test, so the
    stage at ts = 0.5 of the step [0.49, 0.5] already measures the bias (same bug as above)."""
    sim = {"mode": mode}
    healthy = run(tmp_path, sim=sim)
    faulty = run(tmp_path, sensor_faults=[{"kind": "bias", "target": "x11", "start": 0.5, "value": 0.2}],
                 sim=sim)
    k = 50
    np.testing.assert_array_equal(faulty.z[:k], healthy.z[:k])
    np.testing.assert_array_equal(faulty.x[: k + 1], healthy.x[: k + 1])
    np.testing.assert_array_equal(faulty.u[:k], healthy.u[:k])
    assert np.max(np.abs(faulty.x[k + 2:] - healthy.x[k + 2:])) > 1e-6

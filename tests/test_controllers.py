"""The controllers, each against something it cannot be tuned to.

- PID on the double integrator: the closed-loop linear ODE solved by the matrix exponential, and
  RK4's fourth order against it; its sampled-mode integrator is forward Euler;
- computed torque on eq. (38) with no fault and no disturbance: the error obeys
  e'' + k1 e' + k2 e = 0 exactly, to discretisation accuracy; its Newton inversion against the
  analytic inverse of eq. (38) and of the single pendulum's tanh motor (nonaffine in u);
- SMC: the command is its law evaluated on the logged sliding variable, which is the surface of
  the measured error;
- DAFFTTC's robust options: the stage algebra of theta (fuzzy.adaptive) equals plain RK4 with
  every stage state formed, for each leakage and the dead zone; projection bounds ||theta|| at
  every sample; sigma- and e-modification keep eps_hat under their comparison-lemma bounds over
  200 s while the printed law (17) grows past them; the dead zone freezes adaptation;
- the actuator limit is never exceeded by any controller, and the metrics count it;
- batch entries are bit-identical to single runs for every kind.
"""

import math

import numpy as np
import pytest
from oracle import IndependentLoop, pendulums
from scipy.linalg import expm

import fuzzyftc
from fuzzyftc.controllers import controller_kinds, get_controller
from fuzzyftc.controllers.computed_torque import invert_model
from fuzzyftc.scenarios import validate_scenario
from fuzzyftc.simulation.engine import compile_scenario

KINDS = ["daffttc", "adaptive-fuzzy", "pid", "smc", "computed-torque"]


def test_registry_has_the_five_kinds():
    assert set(KINDS) <= set(controller_kinds())
    for kind in KINDS:
        controller = get_controller(kind)
        assert controller.Config.model_fields["kind"].default == kind
        assert all(field.description for name, field in controller.Config.model_fields.items() if name != "kind")


# ---------------------------------------------------------------------------------------------
# PID on y'' = u against the closed form
# ---------------------------------------------------------------------------------------------

KP, KI, KD, N, REF = 4.0, 2.0, 3.0, 20.0, 1.0


def pid_scenario(dt, T=5.0, **sim):
    return validate_scenario({
        "plant": {"name": "double-integrator", "x0": [0.0, 0.0]},
        "reference": {"kind": "constant", "offset": REF},
        "controller": {"kind": "pid", "kp": KP, "ki": KI, "kd": KD, "derivative_filter": N},
        "disturbance": {"kind": "none"},
        "sim": {"T": T, "dt": dt, **sim},
    })


def pid_closed_form(t):
    """X = [y, y', I, w]: y'' = kp e + I + kd N (e - w), I' = ki e, w' = N (e - w), e = r - y."""
    A = np.array([[0.0, 1.0, 0.0, 0.0],
                  [-(KP + KD * N), 0.0, 1.0, -KD * N],
                  [-KI, 0.0, 0.0, 0.0],
                  [-N, 0.0, 0.0, -N]])
    c = np.array([0.0, (KP + KD * N) * REF, KI * REF, N * REF])
    augmented = np.zeros((5, 5))
    augmented[:4, :4], augmented[:4, 4] = A, c
    X0 = np.array([0.0, 0.0, 0.0, REF, 1.0])  # the derivative filter starts at e(0) = r
    return np.array([(expm(augmented * tk) @ X0)[:4] for tk in t])


def test_pid_double_integrator_matches_the_closed_form_to_fourth_order():
    dts = [0.02, 0.01, 0.005]
    errors = []
    for dt in dts:
        r = fuzzyftc.simulate(pid_scenario(dt))
        exact = pid_closed_form(r.t)
        errors.append(np.max(np.abs(r.x[:, 0] - exact[:, 0])))
        np.testing.assert_allclose(r.integral[:, 0], exact[:, 2], atol=50 * errors[-1] + 1e-12)
    assert errors[-1] < 1e-7
    slope = np.polyfit(np.log(dts), np.log(errors), 1)[0]
    assert 3.7 < slope < 4.3, (slope, errors)
    r = fuzzyftc.simulate(pid_scenario(0.005))
    assert abs(r.x[-1, 0] - REF) < 0.05  # it does approach the reference: the test is not vacuous
    assert np.ptp(r.x[:, 0]) > 0.9


def test_pid_measured_derivative_matches_the_closed_form():
    """derivative = "measured": D = kd (r' - y') from the measured velocity, so X = [y, y', I] with
    y'' = kp (r - y) + I - kd y', I' = ki (r - y), integrated to fourth order; and it differs from
    the filtered derivative (the option acts)."""
    A = np.array([[0.0, 1.0, 0.0], [-KP, -KD, 1.0], [-KI, 0.0, 0.0]])
    c = np.array([0.0, KP * REF, KI * REF])
    augmented = np.zeros((4, 4))
    augmented[:3, :3], augmented[:3, 3] = A, c
    X0 = np.array([0.0, 0.0, 0.0, 1.0])
    errors = []
    for dt in (0.02, 0.01):
        sc = pid_scenario(dt).replace({"controller.derivative": "measured"})
        r = fuzzyftc.simulate(sc)
        exact = np.array([(expm(augmented * tk) @ X0)[:3] for tk in r.t])
        errors.append(np.max(np.abs(r.x[:, 0] - exact[:, 0])))
        np.testing.assert_allclose(r.derivative[:, 0], -KD * r.x[:, 1], rtol=1e-12, atol=1e-12)
    assert errors[-1] < 1e-6 and errors[0] / errors[1] > 12  # fourth order: a factor of about 16
    filtered = fuzzyftc.simulate(pid_scenario(0.01))
    assert np.max(np.abs(filtered.x[:, 0] - r.x[:, 0])) > 1e-3
    with pytest.raises(fuzzyftc.ScenarioError, match="controller.derivative = 'measured'"):
        validate_scenario({"plant": {"name": first_order_plant()}, "controller": {"kind": "pid", "derivative": "measured"}})


def first_order_plant() -> str:
    """``y' = u``: a plant whose velocity is not a state (registered once per process)."""
    if "first-order-test" not in fuzzyftc.plant_names():
        @fuzzyftc.plant_dynamics
        def integrator(t, x, u, params, out):
            out[0] = u[0]

        fuzzyftc.register_plant(fuzzyftc.Plant(name="first-order-test", orders=(1,), dynamics=integrator))
    return "first-order-test"


def test_pid_sampled_integrator_is_forward_euler():
    dt = 0.01
    r = fuzzyftc.simulate(pid_scenario(dt, T=2.0, mode="sampled", substeps=4))
    e = REF - r.z[:, 0]
    np.testing.assert_allclose(r.integral[1:, 0], r.integral[:-1, 0] + dt * KI * e[:-1], rtol=1e-12, atol=1e-12)


def test_pid_back_calculation_limits_windup():
    def run(anti_windup):
        sc = pid_scenario(0.01, T=10.0)
        sc = validate_scenario({**fuzzyftc.scenarios.loader.scenario_to_dict(sc),
                                "controller": {"kind": "pid", "kp": KP, "ki": KI, "kd": KD, "derivative_filter": N,
                                               "anti_windup": anti_windup},
                                "actuator": {"limit": 0.5}})
        return fuzzyftc.simulate(sc)

    none, back, clamp = run("none"), run("back-calculation"), run("clamping")
    assert np.max(np.abs(none.ua)) <= 0.5
    overshoot = {name: np.max(r.x[:, 0]) - REF for name, r in (("none", none), ("back", back), ("clamp", clamp))}
    assert overshoot["none"] > 0.3  # integrator windup under the limit
    assert overshoot["back"] < 0.5 * overshoot["none"] and overshoot["clamp"] < 0.5 * overshoot["none"], overshoot
    assert np.max(np.abs(none.integral)) > 2 * np.max(np.abs(back.integral))


# ---------------------------------------------------------------------------------------------
# computed torque
# ---------------------------------------------------------------------------------------------

def ct_scenario(dt, **overrides):
    return fuzzyftc.load_scenario("paper-case1", {"controller.kind": "computed-torque", "controller.K": [4.0, 4.0],
                                                  "disturbance.kind": "none", "sim.T": 5.0, "sim.dt": dt,
                                                  **overrides})


def test_computed_torque_error_dynamics_are_the_designed_ones():
    """Double pole at -2: e(t) = (e0 + (e0' + 2 e0) t) exp(-2 t), e0 = -pi/6, e0' = cos(0) - 0 = 1."""
    dts = [0.02, 0.01]
    errors = []
    for dt in dts:
        r = fuzzyftc.simulate(ct_scenario(dt))
        e0, de0 = -math.pi / 6, 1.0
        exact = (e0 + (de0 + 2 * e0) * r.t) * np.exp(-2 * r.t)
        errors.append(max(np.max(np.abs(r.error[:, i] - exact)) for i in range(2)))
        assert np.max(r.residual) < 1e-8  # the inversion converged at every sample
    assert errors[-1] < 2e-7
    assert 12 < errors[0] / errors[1] < 20, errors  # RK4: fourth order


def test_computed_torque_on_a_nonaffine_plant():
    """Single pendulum with a tanh motor: the same closed-form error while v stays in reach."""
    sc = validate_scenario({"plant": {"name": "single-pendulum", "x0": [0.3, 0.0]},
                            "reference": {"amplitude": 0.5}, "disturbance": {"kind": "none"},
                            "controller": {"kind": "computed-torque", "K": [4.0, 4.0]},
                            "sim": {"T": 5.0, "dt": 0.005}})
    r = fuzzyftc.simulate(sc)
    e0, de0 = -0.3, 0.5
    exact = (e0 + (de0 + 2 * e0) * r.t) * np.exp(-2 * r.t)
    assert np.max(np.abs(r.error[:, 0] - exact)) < 1e-7
    assert np.max(np.abs(r.u)) > 5  # tanh(u/30) is well away from linear at times
    assert np.max(r.residual) < 1e-8


def _ct_data(scenario):
    compiled = compile_scenario(scenario)
    return compiled.controller_data, compiled.plant_data


def test_newton_inversion_matches_the_analytic_inverse_of_eq38():
    data, plant = _ct_data(fuzzyftc.load_scenario("paper-case1", {"controller.kind": "computed-torque"}))
    rng = np.random.default_rng(5)
    for _ in range(50):
        z = rng.uniform(-2, 2, 4)
        v = rng.uniform(-40, 40, 2)
        t = rng.uniform(0, 10)
        data.target[:] = v
        data.command[:] = rng.uniform(-100, 100, 2)  # any warm start
        invert_model(data, t, z, plant)
        free = pendulums(z, np.zeros(2))[[1, 3]]
        analytic = np.array([0.5, 0.625]) * (v - free)  # f_i = f_i(x, 0) + u_i / j_i
        np.testing.assert_allclose(data.command, analytic, rtol=1e-9, atol=1e-9)
        assert np.all(data.residual <= 1e-10 * np.maximum(1, np.abs(v)))


def test_newton_inversion_nonaffine_and_out_of_reach():
    data, plant = _ct_data(validate_scenario({"plant": {"name": "single-pendulum"},
                                              "controller": {"kind": "computed-torque"}}))
    m, l, c, g, tau = 1.0, 1.0, 0.1, 9.81, 30.0
    rng = np.random.default_rng(6)
    for _ in range(50):
        z = rng.uniform(-1, 1, 2)
        free = g / l * math.sin(z[0]) - c * z[1] / (m * l * l)
        v = free + rng.uniform(-0.95, 0.95) * tau / (m * l * l)  # reachable: |tanh| < 1
        data.target[0] = v
        data.command[0] = 0.0
        invert_model(data, 0.0, z, plant)
        analytic = tau * math.atanh((v - free) * m * l * l / tau)
        assert data.command[0] == pytest.approx(analytic, rel=1e-8, abs=1e-8)
    # beyond the motor's reach the inversion stops at a bounded command and reports the residual
    data.target[0] = 100.0
    data.command[0] = 0.0
    invert_model(data, 0.0, np.zeros(2), plant)
    assert abs(data.command[0]) <= data.u_bound
    assert data.residual[0] == pytest.approx(100.0 - tau * math.tanh(data.command[0] / tau), rel=1e-12)
    assert data.residual[0] > 60


# ---------------------------------------------------------------------------------------------
# SMC
# ---------------------------------------------------------------------------------------------

def test_smc_command_is_its_law_on_the_measured_surface():
    pole, gain, width, kp = 3.0, 20.0, 0.3, 5.0
    r = fuzzyftc.simulate(fuzzyftc.load_scenario("paper-case3", {
        "controller": {"kind": "smc", "pole": pole, "gain": gain, "boundary_width": width, "proportional": kp},
        "sim.T": 8.0, "measurement_noise.variance": 0.01}))
    for i in range(2):
        e = r.yd[:, i] - r.z[:, 2 * i]
        de = r.reference(1)[:, i] - r.z[:, 2 * i + 1]
        s = pole * e + de  # (d/dt + lambda) e for n = 2
        np.testing.assert_allclose(r.s[:, i], s, rtol=1e-12, atol=1e-12)
        np.testing.assert_allclose(r.u[:, i], kp * s + gain * np.clip(s / width, -1, 1), rtol=1e-12, atol=1e-12)
    assert np.any(np.abs(r.s) > width) and np.any(np.abs(r.s) < width)  # both sides of the layer


# ---------------------------------------------------------------------------------------------
# DAFFTTC's robust options
# ---------------------------------------------------------------------------------------------

ROBUST_BASE = {"sim.T": 1.0, "sim.dt": 0.01, "disturbance.kind": "none", "controller.robust_term": "tanh",
               "controller.boundary_width": 0.5, "controller.K": [1.0, 2.0], "controller.Q": 1.0}


@pytest.mark.parametrize("options", [
    {},
    {"leakage": "sigma", "leakage_gain": 0.7},
    {"leakage": "e", "leakage_gain": 0.3},
    {"dead_zone": 0.3},
    {"leakage": "sigma", "leakage_gain": 2.0, "dead_zone": 0.2},
], ids=["printed-law", "sigma-modification", "e-modification", "dead-zone", "sigma+dead-zone"])
def test_theta_stage_algebra_equals_plain_rk4(options):
    """fuzzy.adaptive forms no stage state of theta; plain RK4 forms all four. Same numbers."""
    r = fuzzyftc.simulate(fuzzyftc.load_scenario("paper-case1", {
        **ROBUST_BASE, **{f"controller.{k}": v for k, v in options.items()}}))
    loop = IndependentLoop(faults=False, K=[1.0, 2.0], Q=1.0, robust=("tanh", 0.5),
                           leakage=options.get("leakage", "none"), leakage_gain=options.get("leakage_gain", 0.0),
                           dead_zone=options.get("dead_zone", 0.0))
    Z = loop.rk4(0.01, r.t.size - 1)
    x, _, _, th1, th2, eps, sig = loop.slices(Z.T)
    np.testing.assert_allclose(r.x, x.T, rtol=0, atol=1e-11)
    np.testing.assert_allclose(r.eps_hat, eps.T, rtol=0, atol=1e-11)
    theta_norm = np.column_stack([np.linalg.norm(th1, axis=0), np.linalg.norm(th2, axis=0)])
    np.testing.assert_allclose(r.theta_norm, theta_norm, rtol=0, atol=1e-11)
    assert np.max(r.theta_norm) > 0.05  # theta did adapt


def test_theta_projection_holds_the_radius_at_every_sample():
    free = fuzzyftc.simulate(fuzzyftc.load_scenario("paper-case3"))
    radius = 0.5 * float(np.max(free.theta_norm))
    bounded = fuzzyftc.simulate(fuzzyftc.load_scenario("paper-case3", {"controller.theta_radius": radius}))
    assert not bounded.diverged
    assert np.max(free.theta_norm) > 1.9 * radius
    assert np.max(bounded.theta_norm) <= radius * (1 + 1e-12)
    assert np.max(bounded.theta_norm) >= radius * (1 - 1e-9)  # the projection was active
    # with leakage (the other theta update path) too
    both = fuzzyftc.simulate(fuzzyftc.load_scenario("paper-case3", {
        "controller.theta_radius": radius, "controller.leakage": "sigma", "controller.leakage_gain": 0.01}))
    assert np.max(both.theta_norm) <= radius * (1 + 1e-12)


@pytest.fixture(scope="module")
def long_runs():
    base = {"sim.T": 200.0}
    runs = {
        "none": fuzzyftc.load_scenario("paper-case1", base),
        "sigma": fuzzyftc.load_scenario("paper-case1", {**base, "controller.leakage": "sigma",
                                                        "controller.leakage_gain": 0.5}),
        "e": fuzzyftc.load_scenario("paper-case1", {**base, "controller.leakage": "e", "controller.leakage_gain": 0.1}),
    }
    return dict(zip(runs, fuzzyftc.simulate_batch(list(runs.values()), keep="full")))


def test_sigma_modification_keeps_eps_hat_bounded_over_200_s(long_runs):
    """eps_hat' = eta |s| - sigma eps_hat  =>  eps_hat(t) <= max(eps_hat(0), eta sup|s| / sigma)."""
    r = long_runs["sigma"]
    assert not r.diverged
    bound = 1.5 * np.max(np.abs(r.s)) / 0.5
    assert np.max(r.eps_hat) <= 1.02 * bound  # 2 %: |s| between the samples
    late, middle = r.t >= 150, (r.t >= 50) & (r.t < 100)
    assert np.max(r.eps_hat[late]) <= 1.1 * np.max(r.eps_hat[middle])  # not drifting
    printed = long_runs["none"]
    assert printed.eps_hat[-1].min() > 3 * bound  # the printed law (17) only grows
    assert np.all(np.diff(printed.eps_hat, axis=0) >= 0)


def test_e_modification_keeps_eps_hat_below_one_over_nu(long_runs):
    """eps_hat' = eta |s| (1 - nu eps_hat) with eps_hat(0) = 0 stays below 1 / nu = 10."""
    r = long_runs["e"]
    assert not r.diverged
    assert np.max(r.eps_hat) < 10.0
    assert np.max(r.eps_hat) > 5.0  # and it does approach the bound


def test_eps_hat_projection_and_dead_zone():
    capped = fuzzyftc.simulate(fuzzyftc.load_scenario("paper-case1", {"controller.eps_hat_max": 10.0}))
    assert np.max(capped.eps_hat) <= 10.0
    assert np.max(capped.eps_hat) == pytest.approx(10.0, abs=1e-12)
    frozen = fuzzyftc.simulate(fuzzyftc.load_scenario("paper-case1", {"controller.dead_zone": 1e6}))
    assert np.all(frozen.theta_norm == 0.0) and np.all(frozen.eps_hat == 0.0)


@pytest.mark.parametrize("overrides, key", [
    ({"controller.leakage": "sigma"}, "leakage_gain > 0"),
    ({"controller.leakage_gain": 0.5}, "no effect"),
    ({"controller.eps_hat_max": 1.0, "controller.eps_hat0": 2.0}, "below eps_hat0"),
    ({"controller.theta_radius": 0.0}, "> 0"),
])
def test_robust_option_errors(overrides, key):
    with pytest.raises(fuzzyftc.ScenarioError, match=key.replace("(", r"\(")):
        fuzzyftc.load_scenario("paper-case1", overrides)


# ---------------------------------------------------------------------------------------------
# the actuator limit, for every controller
# ---------------------------------------------------------------------------------------------

@pytest.mark.parametrize("kind", KINDS)
def test_actuator_limit_is_never_exceeded(kind):
    overrides = {"controller.kind": kind, "sim.T": 5.0}
    free = fuzzyftc.simulate(fuzzyftc.load_scenario("paper-case1", overrides))
    limit = 0.5 * float(np.max(np.abs(free.u)))  # a limit that this controller does reach
    r = fuzzyftc.simulate(fuzzyftc.load_scenario("paper-case1", {**overrides, "actuator.limit": limit}))
    assert np.max(np.abs(r.ua)) <= limit
    np.testing.assert_array_equal(r.ua, np.clip(r.u, -limit, limit))  # no fault: applied = limited command
    saturated = np.abs(r.u) > limit
    assert saturated.any()
    m = r.metrics()
    dt = r.scenario.sim.dt
    for i, name in enumerate(("u1", "u2")):
        assert m["inputs"][name]["saturated_time"] == pytest.approx(dt * saturated[:, i].sum(), rel=1e-12)
        delivered = np.clip(r.u[:, i], -limit, limit) ** 2
        assert m["inputs"][name]["energy"] == pytest.approx(np.trapezoid(delivered, dx=dt), rel=1e-12)


def test_actuator_limit_per_input_and_with_faults():
    r = fuzzyftc.simulate(fuzzyftc.load_scenario("paper-case3", {"actuator.limit": [50.0, 20.0], "sim.T": 8.0}))
    us = np.clip(r.u, [-50.0, -20.0], [50.0, 20.0])
    assert np.all(np.abs(us) <= [50.0, 20.0])
    # the faults act on the limited command: before the onset the applied input is exactly it
    before = r.t < 5.0
    np.testing.assert_array_equal(r.ua[before], us[before])
    assert np.any(np.abs(r.u[:, 1]) > 20.0)


# ---------------------------------------------------------------------------------------------
# batches and outputs for every kind
# ---------------------------------------------------------------------------------------------

def test_batch_entries_bit_identical_for_every_kind():
    scenarios = [fuzzyftc.load_scenario("paper-case3", {"controller.kind": kind, "sim.T": 6.0, "seed": 3})
                 for kind in KINDS]
    scenarios.append(fuzzyftc.load_scenario("paper-case3", {"controller.kind": "pid", "sim.T": 6.0,
                                                            "sim.mode": "sampled", "sim.substeps": 2,
                                                            "actuator.limit": 30.0}))
    singles = [fuzzyftc.simulate(sc) for sc in scenarios]
    batch = fuzzyftc.simulate_batch(scenarios, keep="full", workers=2)
    metrics_only = fuzzyftc.simulate_batch(scenarios, keep="metrics", workers=2)
    for one, entry, summary in zip(singles, batch, metrics_only):
        for name in ("x", "z", "u", "ua", "uf", "yd"):
            assert np.array_equal(getattr(one, name), getattr(entry, name)), name
        assert one.signals.keys() == entry.signals.keys()
        for name in one.signals:
            assert np.array_equal(one.signals[name], entry.signals[name]), name
        assert entry.metrics() == one.metrics() == summary.metrics()


@pytest.mark.parametrize("kind", KINDS)
def test_every_kind_has_named_columns_and_a_figure(kind, tmp_path):
    r = fuzzyftc.simulate(fuzzyftc.load_scenario("paper-case2", {"controller.kind": kind, "sim.T": 1.0}))
    frame = r.to_pandas()
    for signal in get_controller(kind).signals:
        assert f"{signal}1" in frame.columns and f"{signal}2" in frame.columns
        assert np.all(np.isfinite(frame[f"{signal}1"]))
    m = r.metrics()
    assert ("eps_hat_final" in m["inputs"]["u1"]) == (kind == "daffttc")
    r.plot(tmp_path / "figure.png")
    assert (tmp_path / "figure.png").stat().st_size > 10_000

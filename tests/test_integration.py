"""The compiled closed loop against independent integrations (A12).

a. RK4 convergence order on a linear user plant with an inert controller, against expm.
b. The whole loop (plant (38), fuzzy basis (10), DAFFTTC (14)-(18), Butterworth filter) against an
   independent NumPy right-hand side integrated by scipy's DOP853.
c. Sampled mode: zero-order hold and forward-Euler adaptive laws, reconstructed from the logs.
d. Continuous mode: sigma follows the RK4 amplification factor of sigma' = -delta0 sigma.
"""


import numpy as np
import pytest
from oracle import FILTERED_CENTERS, FILTERED_WIDTH, K_ERR, PHI, Q_ERR, IndependentLoop, pendulums
from scipy import signal
from scipy.integrate import solve_ivp
from scipy.linalg import expm

import fuzzyftc
from fuzzyftc.fuzzy.basis import FuzzyBasis
from fuzzyftc.scenarios import validate_scenario

# --------------------------------------------------------------------------------------------
# a user plant: y'' = -a y - b y' + u  (q = 1, order 2)
# --------------------------------------------------------------------------------------------


@fuzzyftc.plant_dynamics(cache=False)
def linear_second_order(t, x, u, params, out):
    out[0] = -params[0] * x[0] - params[1] * x[1] + u[0]


LINEAR = fuzzyftc.register_plant(
    fuzzyftc.Plant(name="test-integration-linear", orders=(2,), dynamics=linear_second_order,
                   defaults={"a": 2.0, "b": 0.5}, x0=(1.0, -0.5)),
    replace=True,
)
A_LIN = np.array([[0.0, 1.0], [-2.0, -0.5]])
X0_LIN = np.array([1.0, -0.5])

INERT = {"K": [1.0, 2.0], "Q": 1.0, "gamma": 1e-300, "eta": 1e-300, "delta0": 1.0,
         "sigma0": 0.0, "eps_hat0": 0.0, "theta0": 0.0}


def linear_scenario(dt, T=2.0, controller=None, **sim):
    return validate_scenario({
        "name": "linear",
        "plant": {"name": LINEAR.name, "params": {"a": 2.0, "b": 0.5}, "x0": list(X0_LIN)},
        "controller": {**INERT, **(controller or {})},
        "disturbance": {"kind": "none"},
        "sim": {"T": T, "dt": dt, **sim},
    })


def rk4_matrix(h, A):
    Z = h * A
    I = np.eye(A.shape[0])
    return I + Z + Z @ Z / 2 + Z @ Z @ Z / 6 + Z @ Z @ Z @ Z / 24


def test_rk4_order_on_linear_plant():
    T = 2.0
    exact = expm(A_LIN * T) @ X0_LIN
    dts = np.array([0.1, 0.05, 0.025, 0.0125])
    errors = []
    for dt in dts:
        r = fuzzyftc.simulate(linear_scenario(dt, T))
        assert not r.diverged
        assert r.t.size == int(round(T / dt)) + 1
        assert np.max(np.abs(r.u)) < 1e-280  # the controller is inert
        errors.append(np.max(np.abs(r.x[-1] - exact)))
        # exactly the RK4 map of x' = A x, applied N times
        n_steps = r.t.size - 1
        discrete = np.linalg.matrix_power(rk4_matrix(dt, A_LIN), n_steps) @ X0_LIN
        np.testing.assert_allclose(r.x[-1], discrete, rtol=0, atol=1e-13)
    errors = np.array(errors)
    slope = np.polyfit(np.log(dts), np.log(errors), 1)[0]
    assert 3.8 < slope < 4.2, (slope, errors)
    assert errors[0] > 1e-7 and errors[-1] < 1e-8  # well above round-off, and converging


def test_linear_plant_whole_trajectory():
    dt = 0.01
    r = fuzzyftc.simulate(linear_scenario(dt, 2.0))
    exact = np.array([expm(A_LIN * t) @ X0_LIN for t in r.t])
    assert np.max(np.abs(r.x - exact)) < 1e-9
    assert np.max(np.abs(r.x - exact)) > 1e-14  # it is an integration, not the exact map


# --------------------------------------------------------------------------------------------
# b. the whole continuous loop against solve_ivp
# --------------------------------------------------------------------------------------------

GAINS = {"gamma": 2.0, "eta": 1.5, "delta0": 1.5, "sigma0": 1.5, "eps_hat0": 0.0, "theta0": 0.0}
SMOOTH = {
    "sim.T": 2.0, "sim.dt": 0.001, "disturbance.kind": "none",
    "controller.robust_term": "tanh", "controller.boundary_width": PHI,
    "controller.K": K_ERR, "controller.Q": Q_ERR,
    **{f"controller.{k}": v for k, v in GAINS.items()},
}


# The right-hand side is smooth except for |s_i| in eps_hat' = eta |s_i| (17): where s_i changes
# sign, fixed-step RK4 makes an O(dt^2) local error, and DOP853's error estimate is fooled too
# (at rtol = atol = 1e-11 it is off by 3e-7 near those kinks with the Table 6 faults; at 1e-13 it
# agrees with 1e-12 to 4e-9). Hence the reference uses 1e-13, and the faulty case, whose s_i cross
# zero 2-3 times in [0, 2], runs the engine at dt = 0.25 ms (so does the state+filtered case) (at 1 ms its x differs by 3e-7,
# converging like dt^2: 6e-8 at 0.5 ms, 2e-9 at 0.25 ms).
@pytest.mark.parametrize("case, faults, dt, filtered", [
    ("paper-case1", False, 0.001, False), ("paper-case3", True, 0.00025, False), ("paper-case1", False, 0.00025, True)],
    ids=["no-fault", "table6-faults-from-0", "state+filtered-inputs"])
def test_engine_against_solve_ivp(case, faults, dt, filtered):
    overrides = {**SMOOTH, "sim.dt": dt}
    if faults:
        overrides.update({f"faults.{i}.start": 0.0 for i in range(4)})
    if filtered:  # one basis per subsystem (not shared): its own u_f as a fifth input
        overrides.update({"fuzzy.inputs": "state+filtered", "fuzzy.filtered_centers": list(FILTERED_CENTERS),
                          "fuzzy.filtered_widths": FILTERED_WIDTH})
    scenario = fuzzyftc.load_scenario(case, overrides)
    assert len(scenario.faults) == (4 if faults else 0)
    r = fuzzyftc.simulate(scenario)
    assert not r.diverged

    loop = IndependentLoop(faults, filtered)
    sol = solve_ivp(loop.rhs, (0.0, 2.0), loop.initial(), method="DOP853", rtol=1e-13, atol=1e-13,
                    t_eval=r.t)
    assert sol.success
    Z = sol.y.T
    x_ivp = Z[:, :4]
    controls = [loop.control(t, z) for t, z in zip(sol.t, Z)]
    u_ivp = np.array([c[2] for c in controls])
    s_ivp = np.array([c[1] for c in controls])
    ua_ivp = np.array([loop.applied(t, z[:4], c[2]) for t, z, c in zip(sol.t, Z, controls)])
    _, f1, f2, th1, th2, eps, sig = loop.slices(Z.T)
    uf_ivp = np.column_stack([(loop.Cf @ f1)[0], (loop.Cf @ f2)[0]])
    theta_norm = np.column_stack([np.linalg.norm(th1, axis=0), np.linalg.norm(th2, axis=0)])

    assert np.max(np.abs(r.x - x_ivp)) < 1e-7
    assert np.max(np.abs(r.eps_hat - eps.T)) < 1e-7
    assert np.max(np.abs(r.sigma - sig.T)) < 1e-10
    assert np.max(np.abs(r.theta_norm - theta_norm)) < 1e-7
    assert np.max(np.abs(r.s - s_ivp)) < 1e-7
    assert np.max(np.abs(r.u - u_ivp)) < 2e-7
    assert np.max(np.abs(r.ua - ua_ivp)) < 2e-7
    assert np.max(np.abs(r.uf - uf_ivp)) < 1e-7
    # the comparison is not vacuous: the loop did move, and s crossed zero (the |s| kink)
    assert np.ptp(r.x[:, 0]) > 0.3 and np.max(r.eps_hat) > 0.05 and np.max(r.theta_norm) > 0.1
    assert np.any(np.diff(np.sign(r.s), axis=0) != 0)


# --------------------------------------------------------------------------------------------
# c. sampled mode
# --------------------------------------------------------------------------------------------

SAMPLED = {"sim.T": 2.0, "sim.dt": 0.01, "sim.mode": "sampled", "disturbance.kind": "none",
           "controller.K": [1.0, 2.0], "controller.Q": 1.0,
           **{f"controller.{k}": v for k, v in GAINS.items()}}


def sampled_run(substeps, **extra):
    return fuzzyftc.simulate(fuzzyftc.load_scenario("paper-case1", {**SAMPLED, "sim.substeps": substeps, **extra}))


@pytest.fixture(scope="module")
def sampled_runs():
    return {m: sampled_run(m) for m in (1, 4)}


def test_sampled_substeps_differ_but_bounded(sampled_runs):
    one, four = sampled_runs[1], sampled_runs[4]
    for r in (one, four):
        assert not r.diverged and r.metrics()["bounded"] is True
        assert np.all(np.isfinite(r.x)) and np.all(np.isfinite(r.u))
        assert np.max(np.abs(r.x)) < 10
    diff = np.max(np.abs(one.x - four.x))
    assert 1e-12 < diff < 1e-3  # RK4 with 1 or 4 substeps: different, and both close


@pytest.mark.parametrize("substeps", [1, 4])
def test_sampled_adaptive_laws_are_forward_euler(sampled_runs, substeps):
    r = sampled_runs[substeps]
    dt = 0.01
    np.testing.assert_allclose(r.eps_hat[1:], r.eps_hat[:-1] + dt * GAINS["eta"] * np.abs(r.s[:-1]),
                               rtol=1e-12, atol=1e-12)
    np.testing.assert_allclose(r.sigma[1:], r.sigma[:-1] * (1 - dt * GAINS["delta0"]), rtol=1e-12, atol=0)
    np.testing.assert_allclose(r.sigma[:, 0], 1.5 * (1 - dt * 1.5) ** np.arange(r.t.size), rtol=1e-12)


@pytest.mark.parametrize("substeps", [1, 4])
def test_sampled_controller_reconstructed_from_logs(sampled_runs, substeps):
    """theta_(k+1) = theta_k + dt gamma s_k w(z_k), u_k = w_k^T theta_k + sign(s_k) eps_k - sigma_k^2."""
    r = sampled_runs[substeps]
    dt = 0.01
    c = (-3.5, -1.5, 0.0, 1.5, 3.5)
    basis = FuzzyBasis((c,) * 4, ((1.6,) * 5,) * 4)
    theta = np.zeros((2, 625))
    for k in range(r.t.size):
        w = basis.evaluate_direct(r.z[k])
        np.testing.assert_allclose(np.linalg.norm(theta, axis=1), r.theta_norm[k], rtol=1e-11, atol=1e-13)
        u = theta @ w + np.sign(r.s[k]) * r.eps_hat[k] - r.sigma[k] ** 2
        np.testing.assert_allclose(r.u[k], u, rtol=1e-11, atol=1e-11)
        theta = theta + dt * GAINS["gamma"] * r.s[k][:, None] * w[None, :]
    assert np.max(r.theta_norm) > 0.1


@pytest.mark.parametrize("substeps", [1, 4])
def test_sampled_plant_sees_held_command(sampled_runs, substeps):
    """Zero-order hold: x_(k+1) is RK4 with `substeps` steps of eq. (38) fed the constant u_k."""
    r = sampled_runs[substeps]
    h = 0.01 / substeps
    worst = 0.0
    for k in range(r.t.size - 1):
        x = r.x[k].copy()
        u = r.u[k]
        for _ in range(substeps):
            k1 = pendulums(x, u)
            k2 = pendulums(x + h / 2 * k1, u)
            k3 = pendulums(x + h / 2 * k2, u)
            k4 = pendulums(x + h * k3, u)
            x = x + h / 6 * (k1 + 2 * k2 + 2 * k3 + k4)
        worst = max(worst, np.max(np.abs(x - r.x[k + 1])))
    assert worst < 1e-12


def test_sampled_filter_sees_held_command(sampled_runs):
    """The Butterworth filter integrates the held command too: its output after one period is the
    exact ZOH response up to RK4's error."""
    r = sampled_runs[4]
    num, den = signal.butter(2, 1.0, btype="low", analog=True)
    A, Bm, C, D = signal.tf2ss(num, den)
    Ad, Bd, Cd, _, _ = signal.cont2discrete((A, Bm, C, D), 0.01, method="zoh")
    # state of the tf2ss realisation from the logged output is not available, so simulate it
    xf = np.zeros((2, 2))
    worst = 0.0
    for k in range(r.t.size):
        uf = (Cd @ xf.T)[0]
        worst = max(worst, np.max(np.abs(uf - r.uf[k])))
        xf = (Ad @ xf.T + Bd * r.u[k]).T
    assert worst < 1e-8


# --------------------------------------------------------------------------------------------
# d. continuous mode: sigma' = -delta0 sigma by RK4
# --------------------------------------------------------------------------------------------

def test_continuous_sigma_rk4_factor():
    dt, delta0, sigma0 = 0.01, 1.5, 1.5
    r = fuzzyftc.simulate(fuzzyftc.load_scenario("paper-case1", {
        "sim.T": 20.0, "sim.dt": dt, "controller.delta0": delta0, "controller.sigma0": sigma0}))
    assert not r.diverged
    h = delta0 * dt
    factor = 1 - h + h**2 / 2 - h**3 / 6 + h**4 / 24
    k = np.arange(r.t.size)
    expected = sigma0 * factor**k
    for i in range(2):
        np.testing.assert_allclose(r.sigma[:, i], expected, rtol=1e-12, atol=0)
        assert np.max(np.abs(r.sigma[:, i] - sigma0 * np.exp(-delta0 * r.t))) < 1e-8
    # and it is the RK4 factor, not the exact exponential
    assert np.max(np.abs(r.sigma[:, 0] / (sigma0 * np.exp(-delta0 * r.t)) - 1)) > 1e-10

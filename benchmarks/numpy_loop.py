"""The paper's closed loop written the way a researcher would first write it: NumPy, stepping in Python.

The comparison point for fuzzyftc's compiled kernel (benchmarks/single_run.py). It implements the
same discretisation as fuzzyftc's default (classical RK4 of step dt over plant, filter and
adaptive states, the control law evaluated at every stage, the disturbance held over a step, the
faults switched on at the first sample t_k >= T_f), for the two-pendulum plant of eq. (38) and
the three paper cases, with the faults of Tables 5 and 6 written out as Python functions. Only
the random disturbance is taken from fuzzyftc, so that both see the same draws;
tests/test_benchmarks.py checks that the two give the same trajectory.

    python benchmarks/numpy_loop.py paper-case3
"""

from __future__ import annotations

import math
import sys
import time

import numpy as np
from scipy import linalg, signal

# Table 4 and eq. (38)
M = (2.0, 2.5)
J = (0.5, 0.625)
K_SPRING, R, B, L, G = 100.0, 0.5, 0.4, 0.5, 9.81


def plant(x, u, d):
    """Eq. (38): the accelerations of the two pendulums."""
    acc = np.empty(2)
    for i, (own, other) in enumerate(((0, 2), (2, 0))):
        acc[i] = ((M[i] * G * R / J[i] - K_SPRING * R**2 / J[i]) * math.sin(x[own])
                  + K_SPRING * R / (2 * J[i]) * (L - B) + K_SPRING * R**2 / (4 * J[i]) * math.sin(x[other])
                  + u[i] / J[i] + d[i])
    return acc


def case2_faults(t, x, u):
    """Table 5: bias 1, drift 0.7 t, loss of accuracy sin t + 0.7 cos t, effectiveness 0.87."""
    return 0.87 * u + (1.0 + 0.7 * t + math.sin(t) + 0.7 * math.cos(t))


def case3_faults(t, x, u):
    """Table 6, with the global states x11, x12, x21 for both actuators."""
    rho = (3 + math.tanh(-t + 50 * x[2]) / 10) / 4
    ubar = 3.0 + 0.7 * t + (4 + x[0]) * math.cos(2 * t) - (2 + x[1]) * math.sin(2 * t)
    return rho * u + ubar


FAULTS = {"paper-case1": None, "paper-case2": case2_faults, "paper-case3": case3_faults}


def closed_loop_rhs(K, Q, gamma, eta, delta0, disturbance, faults=None, t_fault=5.0,
                    centers=(-3.5, -1.5, 0.0, 1.5, 3.5), width=1.6, filter_order=2, cutoff=1.0):
    """``rhs(t, t_step, k, state) -> (rate, u, ua)`` of the whole loop, state
    ``[x (4), filter (2 n_f), theta (2 x 625), eps_hat (2), sigma (2)]``; ``k`` indexes the
    disturbance held over the sample period, ``t_step`` switches the faults on."""
    A = np.array([[0.0, 1.0], [-K[0], -K[1]]])  # eq. (26)
    P = linalg.solve_continuous_lyapunov(A.T, -Q * np.eye(2))  # eq. (27)
    pb = P[:, 1]
    C = np.asarray(centers)
    _, den = signal.butter(filter_order, cutoff, analog=True)
    a = den[::-1][:-1]  # a_0 .. a_(n-1)
    nf = filter_order
    n_rules = len(C) ** 4

    def rhs(t, t_step, k, state):
        x = state[:4]
        filt = state[4:4 + 2 * nf].reshape(2, nf)
        theta = state[4 + 2 * nf:4 + 2 * nf + 2 * n_rules].reshape(2, n_rules)
        eps_hat = state[-4:-2]
        sigma = state[-2:]
        # eq. (10): Gaussian memberships, product over the 4 inputs, normalised
        mu = np.exp(-0.5 * ((x[:, None] - C[None, :]) / width) ** 2)
        grids = np.meshgrid(*mu, indexing="ij")
        w = np.prod(np.stack(grids), axis=0).ravel(order="F")
        w = w / w.sum()
        u = np.empty(2)
        dtheta = np.empty_like(theta)
        deps = np.empty(2)
        for i in range(2):
            e = np.array([math.sin(t) - x[2 * i], math.cos(t) - x[2 * i + 1]])  # eq. (5), y_d = sin t
            s = e @ pb
            u[i] = w @ theta[i] + np.sign(s) * eps_hat[i] - sigma[i] ** 2  # eqs. (14), (15)
            dtheta[i] = gamma * s * w  # eq. (16)
            deps[i] = eta * abs(s)  # eq. (17)
        dsigma = -delta0 * sigma  # eq. (18)
        ua = faults(t, x, u) if (faults is not None and t_step >= t_fault) else u
        acc = plant(x, ua, disturbance[k])
        dx = np.array([x[1], acc[0], x[3], acc[1]])
        dfilt = np.zeros_like(filt)
        dfilt[:, :-1] = filt[:, 1:]
        dfilt[:, -1] = a[0] * u - filt @ a
        return np.concatenate([dx, dfilt.ravel(), dtheta.ravel(), deps, dsigma]), u, ua

    rhs.n_states = 4 + 2 * nf + 2 * n_rules + 4
    return rhs


def simulate_numpy(K, Q, gamma, eta, delta0, sigma0, x0, T, dt, disturbance, faults=None, **options):
    """RK4 in Python, the control law at every stage. Returns ``(t, x, u, ua)`` at every ``t_k = k dt``."""
    rhs = closed_loop_rhs(K, Q, gamma, eta, delta0, disturbance, faults, **options)
    steps = int(round(T / dt))
    state = np.zeros(rhs.n_states)
    state[:4] = x0
    state[-2:] = sigma0
    xs, us, uas = [], [], []
    for k in range(steps + 1):
        t = k * dt
        k1, u, ua = rhs(t, t, k, state)
        xs.append(state[:4].copy())
        us.append(u)
        uas.append(ua)
        if k == steps:
            break
        k2, _, _ = rhs(t + dt / 2, t, k, state + dt / 2 * k1)
        k3, _, _ = rhs(t + dt / 2, t, k, state + dt / 2 * k2)
        k4, _, _ = rhs(t + dt, t, k, state + dt * k3)
        state = state + dt / 6 * (k1 + 2 * k2 + 2 * k3 + k4)
    return np.arange(steps + 1) * dt, np.array(xs), np.array(us), np.array(uas)


def simulate_preset(name: str, T: float | None = None):
    """Run a paper preset through :func:`simulate_numpy`, with fuzzyftc's disturbance draws."""
    import fuzzyftc
    from fuzzyftc.simulation.engine import compile_scenario

    sc = fuzzyftc.load_scenario(name, {"sim.T": T} if T else None)
    c = sc.controller
    disturbance = compile_scenario(sc).disturbance
    return simulate_numpy(c.K, c.Q, c.gamma, c.eta, c.delta0, c.sigma0, np.array([math.pi / 6, 0, math.pi / 6, 0]),
                          sc.sim.T, sc.sim.dt, disturbance, FAULTS[name])


if __name__ == "__main__":
    name = sys.argv[1] if len(sys.argv) > 1 else "paper-case3"
    t0 = time.perf_counter()
    t, x, u, ua = simulate_preset(name)
    print(f"{name}: {time.perf_counter() - t0:.2f} s for {t.size - 1} steps; x(T) = {x[-1]}")

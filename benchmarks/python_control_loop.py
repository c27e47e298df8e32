"""The same closed loop as a python-control ``nlsys``, simulated with ``input_output_response``.

What a control engineer would write with the field's standard library: the whole loop (plant of
eq. (38), Table 6 faults, fuzzy basis, DAFFTTC, Butterworth filter, adaptive laws) as one
nonlinear I/O system whose input is the process disturbance, integrated by
``input_output_response`` (SciPy's ``solve_ivp``, RK45, python-control's default tolerances).
The disturbance is applied held per sample period, as in fuzzyftc. The discontinuous sign law
makes the adaptive integrator take many small steps; that is part of what is measured.

    python benchmarks/python_control_loop.py [T]
"""

from __future__ import annotations

import math
import sys
import time

import control
import numpy as np
from scipy import linalg, signal

from numpy_loop import FAULTS, plant


def closed_loop_system(K, Q, gamma, eta, delta0, faults, disturbance, dt, t_fault=5.0,
                       centers=(-3.5, -1.5, 0.0, 1.5, 3.5), width=1.6, filter_order=2, cutoff=1.0):
    A = np.array([[0.0, 1.0], [-K[0], -K[1]]])
    pb = linalg.solve_continuous_lyapunov(A.T, -Q * np.eye(2))[:, 1]
    C = np.asarray(centers)
    _, den = signal.butter(filter_order, cutoff, analog=True)
    a = den[::-1][:-1]
    nf = filter_order
    n_rules = len(C) ** 4

    def updfcn(t, state, _inputs, params):
        x = state[:4]
        filt = state[4:4 + 2 * nf].reshape(2, nf)
        theta = state[4 + 2 * nf:4 + 2 * nf + 2 * n_rules].reshape(2, n_rules)
        eps_hat, sigma = state[-4:-2], state[-2:]
        mu = np.exp(-0.5 * ((x[:, None] - C[None, :]) / width) ** 2)
        w = np.prod(np.stack(np.meshgrid(*mu, indexing="ij")), axis=0).ravel(order="F")
        w = w / w.sum()
        u = np.empty(2)
        dtheta = np.empty_like(theta)
        deps = np.empty(2)
        for i in range(2):
            e = np.array([math.sin(t) - x[2 * i], math.cos(t) - x[2 * i + 1]])
            s = e @ pb
            u[i] = w @ theta[i] + np.sign(s) * eps_hat[i] - sigma[i] ** 2
            dtheta[i] = gamma * s * w
            deps[i] = eta * abs(s)
        k = min(int(t / dt), disturbance.shape[0] - 1)  # held per sample period
        ua = faults(t, x, u) if (faults is not None and k * dt >= t_fault) else u
        acc = plant(x, ua, disturbance[k])
        dfilt = np.zeros_like(filt)
        dfilt[:, :-1] = filt[:, 1:]
        dfilt[:, -1] = a[0] * u - filt @ a
        return np.concatenate([[x[1], acc[0], x[3], acc[1]], dfilt.ravel(), dtheta.ravel(), deps, -delta0 * sigma])

    n_states = 4 + 2 * nf + 2 * n_rules + 4
    return control.nlsys(updfcn, lambda t, x, u, params: x[:4], inputs=0, outputs=4, states=n_states,
                         name="daffttc")


def simulate_preset(name: str = "paper-case3", T: float | None = None):
    import fuzzyftc
    from fuzzyftc.simulation.engine import compile_scenario

    sc = fuzzyftc.load_scenario(name, {"sim.T": T} if T else None)
    c = sc.controller
    disturbance = compile_scenario(sc).disturbance
    system = closed_loop_system(c.K, c.Q, c.gamma, c.eta, c.delta0, FAULTS[name], disturbance, sc.sim.dt)
    x0 = np.zeros(system.nstates)
    x0[[0, 2]] = math.pi / 6
    x0[-2:] = c.sigma0
    timepts = np.linspace(0.0, sc.sim.T, sc.sim.steps + 1)
    return control.input_output_response(system, timepts, 0, x0)


if __name__ == "__main__":
    T = float(sys.argv[1]) if len(sys.argv) > 1 else None
    t0 = time.perf_counter()
    response = simulate_preset("paper-case3", T)
    print(f"paper-case3 via python-control: {time.perf_counter() - t0:.1f} s; y(T) = {response.outputs[:, -1]}")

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

from numpy_loop import FAULTS, closed_loop_rhs


def closed_loop_system(K, Q, gamma, eta, delta0, faults, disturbance, dt):
    """The loop of numpy_loop.closed_loop_rhs as an ``nlsys`` (no inputs; outputs the 4 plant states)."""
    rhs = closed_loop_rhs(K, Q, gamma, eta, delta0, disturbance, faults)

    def updfcn(t, state, _inputs, params):
        k = min(int(t / dt), disturbance.shape[0] - 1)  # disturbance held per sample period
        return rhs(t, k * dt, k, state)[0]

    return control.nlsys(updfcn, lambda t, x, u, params: x[:4], inputs=0, outputs=4, states=rhs.n_states,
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

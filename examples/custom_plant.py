"""Bring your own MIMO nonaffine plant: a two-link planar arm with a nonaffine motor model.

A plant in the paper's form (1) is q chains of integrators; you write only the highest
derivatives f_i(x, u) in a Numba-compilable function with the fixed signature
f(t, x, u, params, out), decorate it with @fuzzyftc.plant_dynamics, describe it with
fuzzyftc.Plant and register it. Scenarios then name it in [plant] name = "...".
"""

import math

import fuzzyftc
from fuzzyftc.scenarios import validate_scenario

# parameter indices (the order of `defaults` below)
M1, M2, L1, L2, G, TAU = range(6)


@fuzzyftc.plant_dynamics
def two_link_dynamics(t, x, u, params, out):
    # states: q1 = x[0], q1' = x[1], q2 = x[2], q2' = x[3]; point masses at the link ends
    m1, m2, l1, l2, g = params[M1], params[M2], params[L1], params[L2], params[G]
    q1, dq1, q2, dq2 = x[0], x[1], x[2], x[3]
    c2, s2 = math.cos(q2), math.sin(q2)
    m11 = (m1 + m2) * l1 * l1 + m2 * l2 * l2 + 2.0 * m2 * l1 * l2 * c2
    m12 = m2 * l2 * l2 + m2 * l1 * l2 * c2
    m22 = m2 * l2 * l2
    h = m2 * l1 * l2 * s2
    # nonaffine motors: torque = tau_max * tanh(u / tau_max)
    tau1 = params[TAU] * math.tanh(u[0] / params[TAU])
    tau2 = params[TAU] * math.tanh(u[1] / params[TAU])
    r1 = tau1 + h * (2.0 * dq1 * dq2 + dq2 * dq2) - (m1 + m2) * g * l1 * math.cos(q1) - m2 * g * l2 * math.cos(q1 + q2)
    r2 = tau2 - h * dq1 * dq1 - m2 * g * l2 * math.cos(q1 + q2)
    det = m11 * m22 - m12 * m12
    out[0] = (m22 * r1 - m12 * r2) / det
    out[1] = (m11 * r2 - m12 * r1) / det


TWO_LINK = fuzzyftc.register_plant(fuzzyftc.Plant(
    name="two-link-arm",
    orders=(2, 2),
    dynamics=two_link_dynamics,
    defaults={"m1": 1.0, "m2": 1.0, "l1": 1.0, "l2": 1.0, "g": 9.81, "tau_max": 60.0},
    units={"x11": "rad", "x12": "rad/s", "x21": "rad", "x22": "rad/s", "u1": "N·m", "u2": "N·m"},
    description="two-link planar arm with saturating motors",
    x0=(0.2, 0.0, 0.1, 0.0),
), replace=True)

if __name__ == "__main__":
    scenario = validate_scenario({
        "name": "two-link-stuck-joint",
        "plant": {"name": "two-link-arm"},
        "reference": {"amplitude": [0.5, 0.3], "frequency": 1.0},
        "controller": {"K": [4.0, 4.0], "Q": 30.0, "robust_term": "tanh", "boundary_width": 0.1},
        "disturbance": {"kind": "none"},
        "faults": [
            {"kind": "loss_of_effectiveness", "target": "u2", "start": 4.0, "rho": "0.6 + 0.2*cos(t)"},
            {"target": "u1", "start": 6.0, "end": 8.0, "ubar": "2*sin(3*t) + 0.5*x11"},
        ],
        "sim": {"T": 12.0, "dt": 0.005},
    }, label="custom_plant.py")
    result = fuzzyftc.simulate(scenario)
    m = result.metrics()
    print("bounded:", m["bounded"], " rmse:", {k: round(v["rmse"], 4) for k, v in m["outputs"].items()})
    result.plot("two_link_arm.png")

"""A single inverted pendulum driven through a nonaffine, saturating motor.

A second built-in plant, to show that the controller and engine are not tied to eq. (38): one
subsystem (``q = 1``) of order 2 whose input enters nonaffinely, ``y'' = f(x, u) + d``.

States (rad, rad/s)
    ``x11 = theta`` (angle from the upright), ``x12 = theta'``.
Input (N·m)
    ``u1``: the motor command.
Output
    ``y1 = x11``.

Equation::

    x11' = x12
    x12' = (g / l) sin(x11) - c x12 / (m l^2) + tau_max tanh(u1 / tau_max) / (m l^2) + d(t)

The motor delivers ``tau_max tanh(u / tau_max)``: close to ``u`` for small commands and saturating
at ``tau_max``, a smooth nonaffine input map with ``df/du > 0`` (the class of eq. (2)).

Parameters (defaults): ``m = 1 kg``, ``l = 1 m``, ``c = 0.1 N·m·s`` (viscous friction),
``g = 9.81 m/s^2``, ``tau_max = 30 N·m``.
"""

import math

from .base import Plant, plant_dynamics

MASS, LENGTH, FRICTION, G, TAU_MAX = range(5)


@plant_dynamics
def single_pendulum_dynamics(t, x, u, params, out):
    inertia = params[MASS] * params[LENGTH] ** 2
    torque = params[TAU_MAX] * math.tanh(u[0] / params[TAU_MAX])
    out[0] = (params[G] / params[LENGTH]) * math.sin(x[0]) - params[FRICTION] * x[1] / inertia + torque / inertia


SINGLE_PENDULUM = Plant(
    name="single-pendulum",
    orders=(2,),
    dynamics=single_pendulum_dynamics,
    defaults={"m": 1.0, "l": 1.0, "c": 0.1, "g": 9.81, "tau_max": 30.0},
    units={"x11": "rad", "x12": "rad/s", "u1": "N·m"},
    description="single inverted pendulum with a saturating (nonaffine) motor",
    x0=(0.3, 0.0),
    positive=("m", "l", "g", "tau_max"),
    non_negative=("c",),
)

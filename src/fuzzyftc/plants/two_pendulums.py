"""Two inverted pendulums joined by a spring, eq. (38) of the paper, Table 4 values.

States (rad, rad/s)
    ``x11 = theta_1``, ``x12 = theta_1'``, ``x21 = theta_2``, ``x22 = theta_2'``:
    angular positions of the pendulums from the vertical and their angular velocities.
Inputs (N·m)
    ``u1``, ``u2``: torques of the servomotors at the pendulums' bases.
Outputs
    ``y1 = x11``, ``y2 = x21``.

Equations (38), for ``i = 1, 2`` and ``j`` the other pendulum::

    x_i1' = x_i2
    x_i2' = (m_i g r / j_i - k r^2 / c j_i) sin(x_i1) + k r (l - b) / (2 j_i)
            + k r^2 / (4 j_i) sin(x_j1) + u_i / j_i + d_i(t)

with ``c = 1`` as eq. (38) is written (``spring_form = "paper"``, the default, ambiguity A1) or
``c = 4`` in the form of Spooner and Passino's benchmark (``spring_form = "spooner-passino"``).

Parameters (Table 4): ``m1 = 2 kg``, ``m2 = 2.5 kg``, ``j1 = 0.5 kg m^2``, ``j2 = 0.625 kg m^2``,
``k = 100 N/m``, ``r = 0.5 m``, ``b = 0.4 m``, ``l = 0.5 m``, and ``g = 9.81 m/s^2``.

Source: A. Bounemeur, M. Chemachema, S. Bouzina, "Fuzzy Fault-Tolerant Control Applied on Two
Inverted Pendulums with Nonaffine Nonlinear Actuator Failures", Section 4; J. T. Spooner and
K. M. Passino, "Decentralized adaptive control of nonlinear systems using radial basis neural
networks", IEEE TAC 44(11), 1999.
"""

import math

from .base import Plant, plant_dynamics

# Index of each parameter in the packed vector (the order of ``defaults`` below).
M1, M2, J1, J2, K, R, B, L, G, SPRING_FORM = range(10)


@plant_dynamics
def two_pendulums_dynamics(t, x, u, params, out):
    k, r = params[K], params[R]
    # A1: eq. (38) as written divides the spring's k r^2 term by j_i; Spooner-Passino by 4 j_i.
    spring_divisor = 1.0 if params[SPRING_FORM] == 0.0 else 4.0
    offset = k * r * (params[L] - params[B]) / 2.0
    for i in range(2):
        m = params[M1 + i]
        j = params[J1 + i]
        own = x[2 * i]
        other = x[2 * (1 - i)]
        out[i] = (  # eq. (38)
            (m * params[G] * r / j - k * r * r / (spring_divisor * j)) * math.sin(own)
            + offset / j
            + k * r * r / (4.0 * j) * math.sin(other)
            + u[i] / j
        )


TWO_PENDULUMS = Plant(
    name="two-pendulums",
    orders=(2, 2),
    dynamics=two_pendulums_dynamics,
    defaults={
        "m1": 2.0,
        "m2": 2.5,
        "j1": 0.5,
        "j2": 0.625,
        "k": 100.0,
        "r": 0.5,
        "b": 0.4,
        "l": 0.5,
        "g": 9.81,
        "spring_form": "paper",
    },
    choices={"spring_form": ("paper", "spooner-passino")},
    units={"x11": "rad", "x12": "rad/s", "x21": "rad", "x22": "rad/s", "u1": "N·m", "u2": "N·m"},
    description="two inverted pendulums joined by a spring, eq. (38), Table 4",
    x0=(math.pi / 6, 0.0, math.pi / 6, 0.0),
    positive=("m1", "m2", "j1", "j2", "r", "g"),
    non_negative=("k",),
)

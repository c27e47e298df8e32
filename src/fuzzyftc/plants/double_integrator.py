"""A double integrator, ``y'' = u / m + d``: the linear plant on which controllers have closed forms.

States
    ``x11 = y`` (m), ``x12 = y'`` (m/s).
Input
    ``u1``: force (N).
Output
    ``y1 = x11``.

Equation::

    x11' = x12
    x12' = u1 / m + d(t)

Parameter: ``m = 1 kg``. Used to check controllers against closed-form responses (a PID loop on it
is a linear ODE solved exactly by the matrix exponential) and tuning against analytic optima.
"""

from .base import Plant, plant_dynamics

MASS = 0


@plant_dynamics
def double_integrator_dynamics(t, x, u, params, out):
    out[0] = u[0] / params[MASS]


DOUBLE_INTEGRATOR = Plant(
    name="double-integrator",
    orders=(2,),
    dynamics=double_integrator_dynamics,
    defaults={"m": 1.0},
    units={"x11": "m", "x12": "m/s", "u1": "N"},
    description="double integrator y'' = u/m (linear; closed-form checks)",
    x0=(0.0, 0.0),
    positive=("m",),
    non_negative=(),
)

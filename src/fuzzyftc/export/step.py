"""The exported step: one sample of the kernel's sampled mode, for the controller alone (A12).

:func:`sampled_step` is written in the same restricted Python as the laws and translated with
them; it calls the controller through the loop's own entry names
(:func:`~fuzzyftc.controllers.base.controller_output`, ``controller_advance``), which the
translator resolves to the exported kind's functions, as :func:`~fuzzyftc.simulation.kernel.kernel_for`
does. Per sample ``t_k = k dt`` with the measured state ``z_k`` it does what
:func:`~fuzzyftc.simulation.kernel.closed_loop` does for the controller in sampled mode:

1. ``yd[i, j] = d^j y_di / dt^j (t_k)`` for ``j <= n_i`` (eq. 39, ``_references``);
2. the law at stage 0, node ``h = 0``: the command ``u_k`` and the rates ``r_k`` of the states the
   loop integrates for the controller; the caller holds ``u_k`` over ``[t_k, t_k + dt)`` (ZOH);
3. ``states_(k+1) = states_k + dt r_k`` (forward Euler), then the controller's own ``advance``
   with the Euler weights ``(dt, 0, 0, 0)`` (DAFFTTC: ``theta`` by eq. (16), the projections);
4. only when the law reads the filtered command ``u_f`` (``fuzzy.inputs = "state+filtered"``,
   A4): the Butterworth filter (Fig. 1) fed the command limited to ``[actuator] limit``, by RK4
   with ``sim.substeps`` substeps of ``dt / substeps``, as the loop integrates it with the plant.

One thing the loop does not do: a measurement with a non-finite entry (or a non-finite ``t``)
gives ``u = nan`` and changes nothing else. Where the simulation would stop the run, the firmware
decides, and the states are not poisoned for the samples after.
"""

from __future__ import annotations

import math
from typing import Any, NamedTuple

import numpy as np

from ..controllers.base import controller_advance, controller_output
from ..filters.butterworth import filter_rates
from ..plants import PlantData
from ..references import reference_derivatives
from ..simulation.kernel import RK4_NODES, _limit, _rk4_stage_state, _rk4_update


class SampledStep(NamedTuple):
    """Everything the exported step reads and writes: the root of the C parameter and state structs."""

    controller: Any  # the controller's Data
    plant: PlantData
    reference: np.ndarray  # (q, 5) packed reference signals
    orders: np.ndarray  # (q,) int
    dt: float  # sample period [s]
    states: np.ndarray  # the controller's states that the loop integrates (forward Euler here)
    rates: np.ndarray  # their rates at the sample
    yd: np.ndarray  # (q, n_max + 1) reference derivatives at the sample
    uf: np.ndarray  # (q,) filtered command u_f at the sample
    filtered: bool  # the law reads u_f: integrate the filter (A4)
    substeps: int  # RK4 substeps of the filter per dt
    limit: np.ndarray  # (q,) actuator limits, inf for none
    command: np.ndarray  # (q,) the limited command that feeds the filter
    filter_den: np.ndarray  # (n_f,) Butterworth denominator a_0 .. a_(n_f - 1)
    filter_state: np.ndarray  # (q n_f,) [u_f1, u_f1', ..., u_f2, ...]
    filter_stage: np.ndarray  # (q n_f,) RK4 stage state
    filter_rate: np.ndarray  # (4, q n_f) RK4 stage rates


def sampled_step(step, z, t, u):
    """One sample: ``u`` (q,) from the measured state ``z`` (n,) at time ``t`` [s]; advances the
    controller's states in ``step`` to the next sample (see the module docstring).

    A measurement with a non-finite entry, or a non-finite ``t``, gives ``u = nan`` in every entry
    and leaves the states as they were: the firmware decides what to do (the simulation would
    have stopped such a run), and the next finite sample continues from the last good state."""
    q = step.orders.shape[0]
    if not _finite_measurement(z, t):
        for i in range(q):
            u[i] = math.nan
        return
    for i in range(q):
        reference_derivatives(step.reference, i, t, step.orders[i] + 1, step.yd)
    if step.filtered:
        nf = step.filter_den.shape[0]
        for i in range(q):
            step.uf[i] = step.filter_state[i * nf]
    controller_output(step.controller, 0, 0.0, t, z, step.uf, step.yd, step.states, step.rates, u, step.plant)
    for r in range(step.states.shape[0]):
        step.states[r] += step.dt * step.rates[r]  # forward Euler from the sample's rates
    controller_advance(step.controller, (step.dt, 0.0, 0.0, 0.0), step.states)
    if step.filtered:
        _limit(u, step.limit, step.command)
        count = step.filter_state.shape[0]
        h_sub = step.dt / step.substeps
        for _substep in range(step.substeps):
            for stage in range(4):
                _rk4_stage_state(
                    step.filter_state, step.filter_rate, stage, RK4_NODES[stage] * h_sub, count, step.filter_stage
                )
                filter_rates(stage, step.filter_stage, step.command, q, 0, step.filter_den, step.filter_rate)
            _rk4_update(step.filter_state, step.filter_rate, h_sub, count)


def _finite_measurement(z, t):
    """Whether ``t`` and every entry of ``z`` are finite."""
    if not math.isfinite(t):
        return False
    for j in range(z.shape[0]):
        if not math.isfinite(z[j]):
            return False
    return True


def pack_step(compiled) -> SampledStep:
    """The step's data for a compiled scenario (:func:`fuzzyftc.simulation.engine.compile_scenario`),
    with the controller's initial states and its data packed afresh."""
    scenario, plant = compiled.scenario, compiled.plant
    q, n = plant.q, plant.n_states
    nf = compiled.loop.filter_den.size
    states = compiled.Z0[n + q * nf :].copy()
    filtered = getattr(scenario.fuzzy, "inputs", "state") != "state" and compiled.controller.uses_fuzzy
    return SampledStep(
        controller=compiled.controller.pack(scenario.controller, scenario, plant),
        plant=compiled.plant_data,
        reference=compiled.loop.reference.copy(),
        orders=np.asarray(plant.orders, np.int64),
        dt=float(scenario.sim.dt),
        states=states,
        rates=np.zeros_like(states),
        yd=np.zeros((q, max(plant.orders) + 1)),
        uf=np.zeros(q),
        filtered=bool(filtered),
        substeps=int(scenario.sim.substeps),
        limit=compiled.loop.limit.copy(),
        command=np.zeros(q),
        filter_den=compiled.loop.filter_den.copy(),
        filter_state=np.zeros(q * nf),
        filter_stage=np.zeros(q * nf),
        filter_rate=np.zeros((4, q * nf)),
    )

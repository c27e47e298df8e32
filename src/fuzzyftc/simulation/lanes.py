"""Several runs advanced together, the fuzzy arithmetic in the vector lanes (``simulate_batch``).

One run's loop is sequential in time, but the runs of a batch are independent. :func:`lanes_loop`
advances ``L`` runs (up to :data:`LANES`) step by step, stage by stage:

- per run, on views of that run's structures (:func:`~fuzzyftc.numba_internals.lane_view`):
  the measurement, references, the controller's law outside its fuzzy systems, the actuator
  limit and faults, the plant, the filter, the metrics, RK4 of ``Z`` — the very helpers of
  :mod:`fuzzyftc.simulation.kernel`, so the same code;
- for all runs at once, the run as the innermost, contiguous axis (:mod:`fuzzyftc.fuzzy.lanes`):
  the memberships and their exponentials, the product t-norm, the overlaps, ``w^T theta`` and
  the step of ``theta``.

Per run this is the same sequence of IEEE operations as :func:`~fuzzyftc.simulation.kernel.closed_loop`
(no fast-math, explicit fused multiply-adds, the same exponential), so entry ``i`` of a batch is
bit-identical to ``simulate(scenarios[i])`` (``tests/test_batch.py``).

Supported (:func:`lanes_key`; anything else runs one run per call as before): the ``daffttc``
controller with one fuzzy basis shared by its subsystems (the paper's layout, any plant and
faults), no ``theta_radius``, continuous mode, metrics only (``keep="metrics"``). Runs are put
in one group when every array of their structures has the same shape (the values may differ:
seeds, fault magnitudes, gains, centres).
"""

from __future__ import annotations

import functools
import math
import types

import numba
import numpy as np

from ..controllers.base import Controller, controller_advance, controller_output  # replaced per kind (lanes_kernel_for)
from ..controllers.daffttc import Daffttc
from ..faults.compiled import ExpressionMode, evaluator_for, structure_key
from ..fuzzy.lanes import LANES, lanes_advance, lanes_approximator_output, lanes_stage, pack_lanes
from ..metrics import accumulate
from ..numba_internals import lane_view, unmanaged
from ..plants.base import PlantData
from . import kernel as one_run
from .cache import refresh
from .structures import (
    CANCEL,
    CANCELLED,
    COMPLETED,
    CONTINUOUS,
    DIVERGED,
    OUTCOME,
    PROGRESS,
    STATUS_EVERY,
    STATUS_SIZE,
)

RK4_NODES = one_run.RK4_NODES


def lanes_key(compiled, log_every: int):
    """A key equal for runs that can share a group of lanes, or None if a run cannot go in one."""
    controller = compiled.controller
    if type(controller) is not Daffttc or log_every != 0 or compiled.loop.sim.mode != CONTINUOUS:
        return None
    ap = compiled.controller_data.approximator
    if not ap.shared or ap.theta_radius != np.inf:
        return None
    shapes = []

    def walk(value):
        if isinstance(value, tuple):
            for item in value:
                walk(item)
        elif isinstance(value, np.ndarray):
            shapes.append((value.dtype.str, value.shape))
        else:
            shapes.append(type(value).__name__)

    walk((compiled.plant_arrays, compiled.controller_data, compiled.loop, compiled.Z0))
    return (
        compiled.plant.name,
        compiled.steps,
        compiled.loop.sim.dt,
        tuple(shapes),
        ap.sources.tobytes(),
        ap.n_sets.tobytes(),
        int(ap.leakage),
        structure_key(compiled.loop.programs),  # one evaluator of the fault expressions per group
    )


def stack(items):
    """The structures of several runs as one, the run as the leading axis of every array
    (a scalar becomes a one-dimensional array); :func:`lane_view` reads run ``v`` back."""
    first = items[0]
    if isinstance(first, tuple) and hasattr(first, "_fields"):
        return type(first)(*(stack([item[f] for item in items]) for f in range(len(first))))
    if isinstance(first, np.ndarray):
        return np.ascontiguousarray(np.stack(items))
    return np.array(items)


class LanesControl:
    """The status of a group of runs (one row per lane) and a way to cancel them all."""

    def __init__(self):
        self.status = np.zeros((LANES, STATUS_SIZE))

    def cancel(self) -> None:
        self.status[:, CANCEL] = 1.0


def lanes_loop(dynamics, expressions, plant_arrays, controller, fuzzy, loop, work, metrics, status, samples):
    """Run the ``L`` runs of the stacked structures to their ends (see the module docstring);
    ``samples[v]`` receives what :func:`~fuzzyftc.simulation.kernel.closed_loop` returns for run ``v``."""
    plant_arrays, controller, fuzzy, loop = (
        unmanaged(plant_arrays),
        unmanaged(controller),
        unmanaged(fuzzy),
        unmanaged(loop),
    )
    work, metrics, status, samples = unmanaged(work), unmanaged(metrics), unmanaged(status), unmanaged(samples)
    lanes = LANES
    approximators = controller.approximator
    dt, steps = loop.sim.dt[0], loop.sim.steps[0]
    orders = plant_arrays.orders[0]
    q = orders.shape[0]
    n = work.x_buffer.shape[1]
    nf = loop.filter_den.shape[1]
    filter_offset = n
    controller_offset = n + q * nf
    size = work.Z.shape[1]
    rk4_weights = (dt / 6.0, dt / 3.0, dt / 3.0, dt / 6.0)
    for v in range(lanes):
        samples[v] = -1  # running
        wk, lp = lane_view(work, v), lane_view(loop, v)
        for i in range(1, q):
            wk.same_reference[i] = orders[i] == orders[i - 1]
            for c in range(lp.reference.shape[1]):
                wk.same_reference[i] = wk.same_reference[i] and lp.reference[i, c] == lp.reference[i - 1, c]
    running = lanes

    for k in range(steps + 1):
        t = k * dt
        if k % STATUS_EVERY == 0:
            for v in range(lanes):
                if samples[v] < 0:
                    status[v, PROGRESS] = k
                    if status[v, CANCEL] != 0.0:
                        status[v, OUTCOME] = CANCELLED
                        samples[v] = k
                        running -= 1
        if running == 0:
            break
        for stage in range(4):
            h = RK4_NODES[stage] * dt
            ts = t + h
            latch = stage == 0
            for v in range(lanes):  # per run: up to the controller's fuzzy systems
                if samples[v] >= 0:
                    continue
                wk, lp = lane_view(work, v), lane_view(loop, v)
                Zc = wk.Z
                if stage > 0:
                    one_run._rk4_stage_state(wk.Z, wk.dZ, stage, h, size, wk.Zs)
                    Zc = wk.Zs
                one_run._measure(ts, t, k, Zc, n, lp.sensor, lp.measurement_noise, wk.sensor_latch, latch, wk.z)
                one_run._references(ts, lp.reference, orders, wk.same_reference, wk.yd)
                for i in range(q):
                    wk.uf[i] = Zc[filter_offset + i * nf]
                for j in range(fuzzy.sources.shape[0]):  # fuzzy inputs: measured states, or u_f1 (A4)
                    src = fuzzy.sources[j]
                    fuzzy.inputs[j, v] = wk.z[src] if src >= 0 else wk.uf[0]
            lanes_stage(fuzzy, approximators, stage)  # every run at once
            for v in range(lanes):  # per run: the rest of the stage
                if samples[v] >= 0:
                    continue
                wk, lp, ms = lane_view(work, v), lane_view(loop, v), lane_view(metrics, v)
                pa = lane_view(plant_arrays, v)
                plant = PlantData(dynamics, pa.params, pa.orders, pa.offsets)
                Zc = wk.Z if stage == 0 else wk.Zs
                controller_output(
                    lane_view(controller, v),
                    stage,
                    h,
                    ts,
                    wk.z,
                    wk.uf,
                    wk.yd,
                    Zc[controller_offset:],
                    wk.dZ[stage, controller_offset:],
                    wk.u,
                    plant,
                )
                one_run._limit(wk.u, lp.limit, wk.us)
                one_run._apply_actuator_faults(ts, t, Zc, n, lp, expressions, wk, latch)
                if not one_run._plant_and_filter(
                    ts, k, stage, Zc, n, plant, lp, filter_offset, wk, wk.f_buffer.view(np.int64), status[v]
                ):
                    samples[v] = k
                    running -= 1
                    continue
                if stage == 0:
                    finite = True
                    for i in range(q):
                        if not (math.isfinite(wk.u[i]) and math.isfinite(wk.ua[i])):
                            finite = False
                            break
                        wk.e_true[i] = wk.yd[i, 0] - wk.Z[pa.offsets[i]]  # e_i (5), from the true output
                    if not finite:
                        status[v, OUTCOME] = DIVERGED
                        samples[v] = k
                        running -= 1
                        continue
                    for r in range(ms.final_states.shape[0]):
                        ms.final_states[r] = wk.Z[controller_offset + r]
                    accumulate(k, t, wk.e_true, wk.u, wk.ua, lp.limit, ms)
                    if k == steps:
                        status[v, PROGRESS] = k + 1
                        status[v, OUTCOME] = COMPLETED
                        samples[v] = steps + 1
                        running -= 1
            if running == 0:
                break
        if running == 0:
            break

        lanes_advance(fuzzy, approximators, rk4_weights)  # theta of every run
        for v in range(lanes):
            if samples[v] >= 0:
                continue
            wk, lp = lane_view(work, v), lane_view(loop, v)
            one_run._rk4_update(wk.Z, wk.dZ, dt, size)
            controller_advance(lane_view(controller, v), rk4_weights, wk.Z[controller_offset:])
            bound = lp.sim.bound
            for j in range(n):
                if not (abs(wk.Z[j]) <= bound):  # also catches nan
                    status[v, OUTCOME] = DIVERGED
                    samples[v] = k + 1
                    running -= 1
                    break
    for v in range(lanes):
        if samples[v] < 0:
            status[v, OUTCOME] = COMPLETED
            samples[v] = steps + 1


@numba.njit(inline="always")
def _no_theta_step(ap, weights):
    """The lanes advance ``theta`` themselves (:func:`~fuzzyftc.fuzzy.lanes.lanes_advance`)."""


@functools.cache
def lanes_kernel_for(controller_type: type[Controller]):
    """:func:`lanes_loop` compiled for ``controller_type`` (daffttc), with its law compiled so that
    its fuzzy systems read what the lanes computed (:func:`~fuzzyftc.fuzzy.lanes.lanes_approximator_output`)."""
    law_globals = dict(controller_type.output.__globals__)
    law_globals["approximator_output"] = lanes_approximator_output
    law_globals["approximator_advance"] = _no_theta_step

    def law(function):
        compiled = types.FunctionType(function.__code__, law_globals, function.__name__)
        return numba.njit(inline="always")(compiled)

    namespace = dict(globals())
    namespace["controller_output"] = law(controller_type.output)
    namespace["controller_advance"] = law(controller_type.advance)
    function = types.FunctionType(lanes_loop.__code__, namespace, lanes_loop.__name__)
    function.__qualname__, function.__module__ = lanes_loop.__qualname__, lanes_loop.__module__
    kernel = numba.njit(cache=True, nogil=True, fastmath=one_run.FASTMATH)(function)
    refresh(kernel)
    return kernel


def lanes_arguments(compiled_runs, status, expressions: ExpressionMode = "auto") -> tuple:
    """The arguments of :func:`lanes_loop` for :data:`LANES` compiled scenarios of one
    :func:`lanes_key` (a group of fewer is padded by the caller), ``status`` ``(LANES, STATUS_SIZE)``."""
    from ..metrics import new_metric_state

    first = compiled_runs[0]
    plant = first.plant
    metrics, works = [], []
    for compiled in compiled_runs:
        metrics.append(new_metric_state(compiled.scenario, plant.q, sum(b.size for b in compiled.state_blocks)))
        works.append(
            one_run.new_work(
                compiled.Z0,
                plant.n_states,
                plant.q,
                int(max(plant.orders)),
                compiled.loop.actuator.target.shape[0],
                compiled.loop.sensor.target.shape[0],
            )
        )
    evaluate, compiled = evaluator_for(first.loop.programs, expressions)  # the runs share its structure (lanes_key)
    loop = stack(
        [c.loop._replace(sim=c.loop.sim._replace(log_every=0, compiled_expressions=compiled)) for c in compiled_runs]
    )
    data = [c.controller_data for c in compiled_runs]
    fuzzy = pack_lanes([d.approximator for d in data])
    controller = stack(data)
    # theta lives in the lanes: the runs' own copies are never read, NaN says so if one were
    controller = controller._replace(
        approximator=controller.approximator._replace(theta=np.full_like(controller.approximator.theta, np.nan))
    )
    return (
        plant.compiled_dynamics,
        evaluate,
        stack([c.plant_arrays for c in compiled_runs]),
        controller,
        fuzzy,
        loop,
        stack(works),
        stack(metrics),
        status,
        np.zeros(LANES, dtype=np.int64),
    )


def run_lanes(compiled_runs, control: LanesControl, expressions: ExpressionMode = "auto"):
    """Run compiled scenarios of one :func:`lanes_key` together; returns each run's
    ``(samples, outputs, inputs, final_states, status)`` (the arguments of
    :func:`~fuzzyftc.simulation.engine.summarise` after the compiled scenario)."""
    count = len(compiled_runs)
    if not 1 <= count <= LANES:
        raise ValueError(f"run_lanes: {count} runs, expected 1 to {LANES}")
    for c in compiled_runs:
        c.runs += 1
    # a group of fewer runs is padded with copies of its last run (stacking copies every array)
    compiled_runs = list(compiled_runs) + [compiled_runs[-1]] * (LANES - count)
    arguments = lanes_arguments(compiled_runs, control.status, expressions)
    kernel = lanes_kernel_for(type(compiled_runs[0].controller))  # type: ignore[arg-type]  # a class is hashable
    kernel(*arguments)
    stacked_metrics, samples = arguments[7], arguments[9]
    return [
        (
            int(samples[v]),
            stacked_metrics.outputs[v].copy(),
            stacked_metrics.inputs[v].copy(),
            stacked_metrics.final_states[v].copy(),
            control.status[v].copy(),
        )
        for v in range(count)
    ]

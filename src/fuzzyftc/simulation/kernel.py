"""The compiled closed loop: plant, faults, disturbance, any controller, filter, RK4, logging.

One call of :func:`closed_loop` runs one whole simulation with no Python in its loop. Everything
it needs arrives as preallocated arrays in named structures (QuantEcon style): validation,
seeding, random draws and allocation are done by :mod:`fuzzyftc.simulation.engine`.

The integrated state is one vector::

    Z = [ x (n states) | filter states (q * n_f) | the controller's states ]

The loop knows nothing of any one controller: it is written against the names
:func:`~fuzzyftc.controllers.base.controller_output` (and ``controller_advance``,
``controller_log``), and :func:`kernel_for` compiles one specialisation of it per controller kind
with that kind's functions in their place, inlined by Numba. A controller may keep states of its
own that it advances itself (DAFFTTC's ``theta``, see :mod:`fuzzyftc.fuzzy.adaptive`).

At every stage the loop measures the state (noise, sensor faults), evaluates the references and
the controller, limits the command to the actuator's range (``[actuator] limit``), applies the
actuator faults, and evaluates the plant (1) with the applied input and the Butterworth filter
(Fig. 1) fed the limited command.

Modes (ambiguity A12):

``continuous`` (0, default)
    ``Z`` integrated by classical fixed-step RK4 of step ``dt``; the measurement, the control law,
    the faults and the plant are evaluated at each of the four stages, as a fixed-step ode4 run of
    the paper's Simulink-style diagram does. Disturbance and noise are held over a step.
``sampled`` (1)
    The control law is evaluated once per ``dt`` and held (zero-order hold); the controller's
    states advance by forward Euler; plant and filter by RK4 with ``substeps`` per ``dt``.

Sample ``k`` holds the state at ``t_k = k dt`` and the control evaluated there. Every sample
feeds the streaming metrics (:mod:`fuzzyftc.metrics`); every ``log_every``-th is written to the
logs (``log_every = 0``: metrics only, memory independent of the horizon). Every
``STATUS_EVERY`` samples the loop writes its progress into the status array and stops if the
caller has asked it to.

Why the code looks the way it does (docs/performance.md has the measurements):

- every array is reached through views without reference counting
  (:mod:`fuzzyftc.numba_internals`): the atomic updates dominated the loop before;
- the stage buffers are ``(4, ...)`` arrays indexed by the stage, so that each helper has a
  single call site and is inlined once;
- loops index with loop variables, so Numba emits no negative-index wraparound and LLVM
  vectorises them;
- no fast-math flags (``FASTMATH = False``): every operation rounds as written, wherever it is
  inlined and however LLVM vectorises it, so that a batch of runs in the vector lanes
  (:mod:`fuzzyftc.simulation.lanes`) computes per run exactly what this loop computes. The long
  sums are written in a fixed order with explicit fused multiply-adds instead
  (:mod:`fuzzyftc.fuzzy.basis`).
"""

from __future__ import annotations

import functools
import math
import types

import numba
import numpy as np

from ..controllers.base import controller_advance, controller_log, controller_output
from ..faults.expressions import MAX_STACK, evaluate_program
from ..faults.sensor import BIAS, DRIFT, GAIN, NOISE, STUCK
from ..filters.butterworth import filter_rates
from ..metrics import accumulate
from ..numba_internals import unmanaged
from ..plants.base import PlantData
from ..references import reference_derivatives
from .cache import refresh
from .structures import (
    CANCEL,
    CANCELLED,
    COMPLETED,
    CONTINUOUS,
    DIVERGED,
    ERROR_OUTPUT,
    ERROR_STAGE,
    ERROR_TIME,
    OUTCOME,
    PLANT_ERROR,
    PROGRESS,
    STATUS_EVERY,
    UNWRITTEN_BITS,
    Work,
)

# No fast-math flags at all. Reassociation is out because with it LLVM's choice of vector width
# for a reduction differed between the loop compiled in memory and the same loop loaded from
# Numba's disk cache, so a run's bits depended on whether the cache was warm
# (tests/test_determinism.py checks both ways agree). Contraction of a*b + c into FMAs is out too:
# LLVM fuses where it likes, which differs between this loop and the lanes loop of a batch
# (:mod:`fuzzyftc.simulation.lanes`); the fused multiply-adds the long sums need are written out
# instead (:func:`~fuzzyftc.numba_internals.fused_multiply_add`). No-NaN/no-inf
# assumptions stay out, so divergence checks stay exact.
FASTMATH = False
RK4_NODES = (0.0, 0.5, 0.5, 1.0)


@numba.njit(cache=True, inline="always")
def _measure(t, t_step, k, Zs, n, sensor, measurement_noise, sensor_latch, latch_now, z):
    """Measured state ``z``: the true state plus noise, then the active sensor faults (A6, A10).

    A fault is active over a whole step when the step's start ``t_step = t_k`` is in its window, so
    that no RK4 stage of the step before the onset sees it (a fault starts at the first sample
    ``t_k >= start``, like the latching of ``stuck`` faults, A14); ``t`` is the stage time.
    """
    row = min(k, measurement_noise.shape[0] - 1)  # a single row: constant (e.g. zero) noise
    for j in range(n):
        z[j] = Zs[j] + measurement_noise[row, j]
    for f in range(sensor.target.shape[0]):
        if not (sensor.start[f] <= t_step < sensor.end[f]):
            continue
        j = sensor.target[f]
        kind = sensor.kind[f]
        if kind == BIAS:
            z[j] += sensor.value[f]
        elif kind == DRIFT:
            z[j] += sensor.value[f] * (t - sensor.start[f])
        elif kind == GAIN:
            z[j] *= sensor.value[f]
        elif kind == NOISE:
            z[j] += sensor.value[f] * sensor.unit_noise[k, f]
        elif kind == STUCK:
            if math.isnan(sensor_latch[f]):
                if not latch_now:
                    continue
                sensor_latch[f] = z[j]
            z[j] = sensor_latch[f]


@numba.njit(cache=True, inline="always")
def _references(t, reference, orders, same_reference, yd):
    """``yd[i, j] = d^j y_di / dt^j`` for ``j <= n_i`` (eq. 39); subsystems tracking the same
    signal as the previous one share its sine and cosine."""
    for i in range(orders.shape[0]):
        if i == 0 or not same_reference[i]:
            reference_derivatives(reference, i, t, orders[i] + 1, yd)
        else:
            for j in range(orders[i] + 1):
                yd[i, j] = yd[i - 1, j]


@numba.njit(cache=True, inline="always")
def _limit(u, limit, us):
    """The command the actuator can take: ``sat(u)`` within ``[-limit, limit]`` (``[actuator]``)."""
    for i in range(u.shape[0]):
        us[i] = min(max(u[i], -limit[i]), limit[i]) if limit[i] < math.inf else u[i]


@numba.njit(cache=True, inline="always")
def _apply_actuator_faults(t, t_step, Zs, n, loop, expressions, work, latch_now):
    """``u^f = rho(x, t) u + ubar(x, t)`` (Table 1, eq. 3) for every actuator (A9 composition):
    ``work.ua`` from the limited command ``work.us``.

    Windows are tested at the step's start ``t_step`` (see :func:`_measure`); the expressions are
    evaluated at the stage time ``t`` and true state ``x``: by ``expressions``, the programs'
    compiled function (:mod:`fuzzyftc.faults.compiled`), if ``loop.sim.compiled_expressions``,
    else by the interpreter, inlined here (called through a function pointer it cost 8 % of a
    paper-case3 run, measured).
    """
    faults, programs, compiled = loop.actuator, loop.programs, loop.sim.compiled_expressions
    u, ua, rho, ubar = work.us, work.ua, work.rho, work.ubar
    variables, stack, actuator_latch = work.variables, work.stack, work.actuator_latch
    q = u.shape[0]
    variables[0] = t
    for j in range(n):
        variables[1 + j] = Zs[j]
    for i in range(q):
        variables[1 + n + i] = u[i]
        rho[i] = 1.0
        ubar[i] = 0.0
    for f in range(faults.target.shape[0]):
        if not (faults.start[f] <= t_step < faults.end[f]):
            continue
        values = (1.0, 0.0)  # (rho_f, ubar_f)
        for which in range(2):  # one call site of the evaluator for both programs
            p = faults.rho[f] if which == 0 else faults.ubar[f]
            if p >= 0:
                if compiled:
                    value = expressions(p, variables, programs.args, programs.ops, programs.bounds, stack)
                else:
                    value = evaluate_program(
                        programs.ops, programs.args, programs.bounds[p], programs.bounds[p + 1], variables, stack
                    )
                values = (value, values[1]) if which == 0 else (values[0], value)
        for i in range(q):
            if faults.target[f] >= 0 and faults.target[f] != i:
                continue
            if faults.stuck[f]:
                if math.isnan(actuator_latch[f, i]):
                    if not latch_now:
                        continue  # the command is latched at the first sample at or after start
                    actuator_latch[f, i] = u[i]
                rho[i] = 0.0
                ubar[i] += actuator_latch[f, i]
            rho[i] *= values[0]
            ubar[i] += values[1]
    for i in range(q):
        ua[i] = rho[i] * u[i] + ubar[i]


@numba.njit(cache=True, inline="always")
def _plant_and_filter(t, k, stage, Zs, n, plant, loop, filter_offset, work, f_bits, status):
    """Rates of the plant (1) with input ``work.ua`` and of the Butterworth filter (Fig. 1) fed
    ``work.us``, into ``work.dZ[stage]``.

    Returns False, with the place written into ``status``, if the plant's function left an output
    unwritten (``f_bits`` is ``work.f_buffer`` seen as integers, made once by the caller)."""
    ua, us, dZ, x_buffer, f_buffer = work.ua, work.us, work.dZ, work.x_buffer, work.f_buffer
    disturbance, filter_den = loop.disturbance, loop.filter_den
    for j in range(n):
        x_buffer[j] = Zs[j]
    for i in range(f_buffer.shape[0]):
        f_bits[i] = UNWRITTEN_BITS
    plant.dynamics(t, x_buffer, ua, plant.params, f_buffer)
    for i in range(f_buffer.shape[0]):
        if f_bits[i] == UNWRITTEN_BITS:
            status[OUTCOME] = PLANT_ERROR
            status[ERROR_TIME] = t
            status[ERROR_STAGE] = stage
            status[ERROR_OUTPUT] = i
            return False
    orders, offsets = plant.orders, plant.offsets
    q = orders.shape[0]
    row = min(k, disturbance.shape[0] - 1)
    for i in range(q):
        off = offsets[i]
        for j in range(orders[i] - 1):
            dZ[stage, off + j] = Zs[off + j + 1]  # integrator chain of (1)
        dZ[stage, off + orders[i] - 1] = f_buffer[i] + disturbance[row, i]  # y_i^(n) = f_i(x, u_i) + d_i(t)
    filter_rates(stage, Zs, us, q, filter_offset, filter_den, dZ)
    return True


@numba.njit(cache=True, fastmath=FASTMATH, inline="always")
def _rk4_stage_state(Z, dZ, stage, h, count, Zs):
    """Stage state ``Zs = Z + h k_(stage-1)`` over the first ``count`` entries (``h = 0``: a copy)."""
    previous = max(stage - 1, 0)
    for r in range(count):
        Zs[r] = Z[r] + h * dZ[previous, r]


@numba.njit(cache=True, fastmath=FASTMATH, inline="always")
def _rk4_update(Z, dZ, h, count):
    """``Z += h/6 (k1 + 2 k2 + 2 k3 + k4)`` over the first ``count`` entries."""
    c = h / 6.0
    for r in range(count):
        Z[r] += c * (dZ[0, r] + 2.0 * (dZ[1, r] + dZ[2, r]) + dZ[3, r])


def closed_loop(dynamics, expressions, plant_arrays, controller, loop, Z0, logs, metrics, status):
    """Run one closed-loop simulation; returns the number of valid samples.

    Parameters
    ----------
    dynamics : cfunc of ``PLANT_SIGNATURE``
        The plant's compiled highest derivatives ``f_i(x, u)``.
    expressions : cfunc of :data:`~fuzzyftc.faults.compiled.EXPRESSION_SIGNATURE`
        The compiled programs of ``loop.programs`` (the fault expressions), used if
        ``loop.sim.compiled_expressions`` (:func:`~fuzzyftc.faults.compiled.evaluator_for`).
    plant_arrays : PlantArrays
        Its parameters, orders and offsets.
    controller : the controller's ``Data``
        Its parameters and states (:mod:`fuzzyftc.controllers.base`); updated in place.
    loop : LoopInputs
        References, filter, actuator limits, faults, noise and the simulation settings.
    Z0 : float array
        Initial ``[x, filter, controller states]``.
    logs : Logs
        Arrays with one row per logged sample.
    metrics : MetricState
        Settings and accumulators of :func:`fuzzyftc.metrics.accumulate`, and the controller's
        states at the last good sample.
    status : (STATUS_SIZE,) float array
        Shared with the caller: the loop writes ``PROGRESS`` and ``OUTCOME`` and stops when the
        caller sets ``CANCEL``.

    Returns
    -------
    int
        Samples computed; ``steps + 1`` unless the run diverged (a non-finite value, or a state
        beyond ``bound``) or was cancelled, in which case the loop stops after the last good sample.
    """
    plant = PlantData(dynamics, plant_arrays.params, plant_arrays.orders, plant_arrays.offsets)
    q = plant.orders.shape[0]
    n = 0
    for i in range(q):
        n += plant.orders[i]
    # state, stage buffers and work arrays, allocated once per run
    work = new_work(Z0, n, q, plant.orders.max(), loop.actuator.target.shape[0], loop.sensor.target.shape[0])
    # the work arrays stay alive until the time loop returns: its unmanaged views are safe
    return time_loop(plant, expressions, controller, loop, work, logs, metrics, status)


@numba.njit(cache=True, inline="always")
def new_work(Z0, n, q, max_order, actuator_faults, sensor_faults):
    """One run's :class:`~fuzzyftc.simulation.structures.Work`: the state ``Z0`` copied twice (state
    and stage), the stage rates and every work array of the loop, zeroed; fault latches NaN."""
    size = Z0.shape[0]
    return Work(
        Z=Z0.copy(),
        Zs=Z0.copy(),
        dZ=np.zeros((4, size)),
        z=np.zeros(n),
        u=np.zeros(q),
        us=np.zeros(q),
        ua=np.zeros(q),
        rho=np.zeros(q),
        ubar=np.zeros(q),
        uf=np.zeros(q),
        yd=np.zeros((q, max_order + 1)),
        e_true=np.zeros(q),
        x_buffer=np.zeros(n),
        f_buffer=np.zeros(q),
        variables=np.zeros(1 + n + q),
        stack=np.zeros(MAX_STACK),
        actuator_latch=np.full((actuator_faults, q), np.nan),
        sensor_latch=np.full(sensor_faults, np.nan),
        same_reference=np.zeros(q, dtype=np.bool_),
    )


def time_loop(plant, expressions, controller, loop, work, logs, metrics, status):
    """The time loop of :func:`closed_loop`, on unmanaged views of every array (the caller holds
    all of them for the whole call)."""
    plant, controller, loop = unmanaged(plant), unmanaged(controller), unmanaged(loop)
    logs, metrics, status, work = unmanaged(logs), unmanaged(metrics), unmanaged(status), unmanaged(work)
    dt, steps, mode, substeps, bound, log_every, _ = loop.sim
    Z, Zs, dZ, z, u, us, ua = work.Z, work.Zs, work.dZ, work.z, work.u, work.us, work.ua
    yd, uf, final_states = work.yd, work.uf, metrics.final_states
    orders, offsets = plant.orders, plant.offsets
    reference, same_reference = loop.reference, work.same_reference
    for i in range(1, orders.shape[0]):
        same_reference[i] = orders[i] == orders[i - 1]
        for c in range(reference.shape[1]):
            same_reference[i] = same_reference[i] and reference[i, c] == reference[i - 1, c]

    n = work.x_buffer.shape[0]
    q = orders.shape[0]
    nf = loop.filter_den.shape[0]
    filter_offset = n
    controller_offset = n + q * nf
    size = Z.shape[0]
    # sampled mode integrates plant and filter by RK4, the controller's states by Euler
    n_rk = size if mode == CONTINUOUS else controller_offset
    states_of_Z, states_of_Zs = Z[controller_offset:], Zs[controller_offset:]
    f_bits = work.f_buffer.view(np.int64)
    # the controller's rates at each stage, as views made once: a slice made in the loop costs
    # reference-count calls even on unmanaged arrays (2 % of a paper-case3 run, measured)
    stage_rates = (
        dZ[0, controller_offset:],
        dZ[1, controller_offset:],
        dZ[2, controller_offset:],
        dZ[3, controller_offset:],
    )
    rk4_weights = (dt / 6.0, dt / 3.0, dt / 3.0, dt / 6.0)
    euler_weights = (dt, 0.0, 0.0, 0.0)

    for k in range(steps + 1):
        t = k * dt
        if k % STATUS_EVERY == 0:
            status[PROGRESS] = k
            if status[CANCEL] != 0.0:
                status[OUTCOME] = CANCELLED
                return k
        # stages 0-3 of RK4 (continuous) or the one control evaluation of the sample (sampled)
        for stage in range(4 if mode == CONTINUOUS else 1):
            h = RK4_NODES[stage] * dt
            ts = t + h
            if stage == 0:  # the sample itself
                Zc = Z
                states = states_of_Z
            else:
                _rk4_stage_state(Z, dZ, stage, h, size, Zs)
                Zc = Zs
                states = states_of_Zs
            latch = stage == 0  # stuck faults latch at the sample itself
            _measure(ts, t, k, Zc, n, loop.sensor, loop.measurement_noise, work.sensor_latch, latch, z)
            _references(ts, reference, orders, same_reference, yd)
            for i in range(q):
                uf[i] = Zc[filter_offset + i * nf]
            controller_output(controller, stage, h, ts, z, uf, yd, states, stage_rates[stage], u, plant)
            _limit(u, loop.limit, us)
            _apply_actuator_faults(ts, t, Zc, n, loop, expressions, work, latch)
            if not _plant_and_filter(ts, k, stage, Zc, n, plant, loop, filter_offset, work, f_bits, status):
                return k
            if stage == 0:  # the sample: check, measure, log
                for i in range(q):
                    if not (math.isfinite(u[i]) and math.isfinite(ua[i])):
                        status[OUTCOME] = DIVERGED
                        return k
                    work.e_true[i] = yd[i, 0] - Z[offsets[i]]  # e_i (5), from the true output
                for r in range(final_states.shape[0]):
                    final_states[r] = states_of_Z[r]
                accumulate(k, t, work.e_true, u, ua, loop.limit, metrics)
                if log_every > 0 and k % log_every == 0:
                    row = k // log_every
                    for j in range(n):
                        logs.x[row, j] = Z[j]
                        logs.z[row, j] = z[j]
                    for i in range(q):
                        logs.u[row, i] = u[i]
                        logs.ua[row, i] = ua[i]
                        logs.uf[row, i] = Z[filter_offset + i * nf]
                    controller_log(controller, states_of_Z, logs.controller[row])
                if k == steps:
                    status[PROGRESS] = k + 1
                    status[OUTCOME] = COMPLETED
                    return steps + 1

        if mode == CONTINUOUS:
            _rk4_update(Z, dZ, dt, size)
            controller_advance(controller, rk4_weights, states_of_Z)
        else:
            # zero-order hold of u; the controller's states by forward Euler from the sample's rates
            for r in range(n_rk, size):
                Z[r] += dt * dZ[0, r]
            controller_advance(controller, euler_weights, states_of_Z)
            h_sub = dt / substeps
            for sub in range(substeps):
                for stage in range(4):
                    h = RK4_NODES[stage] * h_sub
                    ts = t + sub * h_sub + h
                    _rk4_stage_state(Z, dZ, stage, h, n_rk, Zs)
                    _apply_actuator_faults(ts, t, Zs, n, loop, expressions, work, False)
                    if not _plant_and_filter(ts, k, stage, Zs, n, plant, loop, filter_offset, work, f_bits, status):
                        return k
                _rk4_update(Z, dZ, h_sub, n_rk)

        # divergence: the controller's states enter u, which is checked at every sample
        for j in range(n):
            if not (abs(Z[j]) <= bound):  # also catches nan
                status[OUTCOME] = DIVERGED
                return k + 1
    status[OUTCOME] = COMPLETED
    return steps + 1


@functools.cache
def kernel_for(controller_type: type, builtin: bool = True):
    """:func:`closed_loop` compiled for one controller kind, its functions inlined.

    The loop's code objects are reused with globals in which the three controller entries are the
    kind's own functions (Numba's untyped inliner then treats them as the helpers above). The disk
    cache is keyed by the code and the argument types, and every controller's ``Data`` type is
    its own, so each kind has its own cache entry. A user's controller (``builtin`` false) is
    compiled once per process instead: its module may change between runs and its types may not
    be importable by the cache.
    """
    namespace = dict(globals())
    for name in ("output", "advance", "log"):
        namespace[f"controller_{name}"] = numba.njit(inline="always")(getattr(controller_type, name))

    def specialise(template, **flags):
        function = types.FunctionType(template.__code__, namespace, template.__name__)
        function.__qualname__, function.__module__ = template.__qualname__, template.__module__
        function.__doc__ = template.__doc__
        return numba.njit(cache=builtin, fastmath=FASTMATH, **flags)(function)

    namespace["time_loop"] = specialise(time_loop)
    # nogil: independent runs can share a process's threads (fuzzyftc.simulate_batch)
    kernel = specialise(closed_loop, nogil=True)
    if builtin:
        for dispatcher in (kernel, namespace["time_loop"]):
            refresh(dispatcher)
    return kernel

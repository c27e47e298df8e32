"""The compiled closed loop: plant, faults, disturbance, fuzzy basis, DAFFTTC, filter, RK4, logging.

One call of :func:`closed_loop` runs one whole simulation with no Python in its loop. Everything
it needs arrives as preallocated arrays (QuantEcon style): validation, seeding, random draws and
allocation are done by :mod:`fuzzyftc.simulation.engine`.

The integrated state is a vector ``Z`` and a matrix ``Theta`` (every subsystem has the same rule
count, one ``[fuzzy]`` layout)::

    Z     = [ x (n states) | filter states (q * n_f) | eps_hat (q) | sigma (q) ]
    Theta = [ theta_1 ; ... ; theta_q ]          (q, N): the rule conclusions, eqs. (9), (16)

Modes (ambiguity A12):

``continuous`` (0, default)
    ``Z`` and ``Theta`` integrated by classical fixed-step RK4 of step ``dt``; the measurement, the
    control law (14)-(15), the faults and the plant are evaluated at each of the four stages, as a
    fixed-step ode4 run of the paper's Simulink-style diagram does. Disturbance and noise are held
    over a step.
``sampled`` (1)
    The control law is evaluated once per ``dt`` and held (zero-order hold); the adaptive laws
    (16)-(18) advance by forward Euler; plant and filter by RK4 with ``substeps`` per ``dt``.

Sample ``k`` holds the state at ``t_k = k dt`` and the control evaluated there. Every sample
feeds the streaming metrics (:mod:`fuzzyftc.metrics`); every ``log_every``-th is written to the
logs (``log_every = 0``: metrics only, memory independent of the horizon).

Why the code looks the way it does (docs/performance.md has the measurements):

- every array is indexed, never sliced, inside the time loop: a view costs two atomic
  reference-count updates, which dominated the loop when it still made them;
- the stage buffers are ``(4, ...)`` arrays indexed by the stage, so that each helper has a
  single call site and is inlined once;
- ``theta`` has no RK4 stage state: its rate (16) does not depend on it, so each stage needs only
  ``w^T theta_k`` and ``w^T w_(stage-1)``, and the step one weighted sum of the four ``w``
  (see :func:`_control_law`, :func:`_theta_update`); this cut the memory traffic of a step by half;
- loops over rules index with loop variables, so Numba emits no negative-index wraparound and
  LLVM vectorises them; ``FAST`` allows reassociating the ``w^T theta`` reduction.
"""

from __future__ import annotations

import math

import numba
import numpy as np

from ..controllers.daffttc import robust_term, sliding_variable
from ..faults.expressions import MAX_STACK, evaluate_program
from ..faults.sensor import BIAS, DRIFT, GAIN, NOISE, STUCK
from ..fuzzy.basis import clip_bounds, firing_strengths, normalized_memberships
from ..metrics import accumulate
from ..references import reference_derivatives
from .unmanaged import unmanaged

# Reassociation lets LLVM vectorise the reductions (w^T theta) and contract a*b + c into FMAs;
# no-NaN/no-inf assumptions are deliberately left out, so divergence checks stay exact.
FAST = {"reassoc", "contract", "nsz"}
CONTINUOUS, SAMPLED = 0, 1
MODES = ("continuous", "sampled")
# columns of the controller gains array, one row per subsystem
GAMMA, ETA, DELTA0, ROBUST_KIND, BOUNDARY_WIDTH = range(5)
RK4_NODES = (0.0, 0.5, 0.5, 1.0)


@numba.njit(cache=True, inline="always")
def _measure(t, t_step, k, Zs, n, target, kind, start, end, value, unit_noise, measurement_noise,
             sensor_latch, latch_now, z):
    """Measured state ``z``: the true state plus noise, then the active sensor faults (A6, A10).

    A fault is active over a whole step when the step's start ``t_step = t_k`` is in its window, so
    that no RK4 stage of the step before the onset sees it (a fault starts at the first sample
    ``t_k >= start``, like the latching of ``stuck`` faults); ``t`` is the stage time.
    """
    row = min(k, measurement_noise.shape[0] - 1)  # a single row: constant (e.g. zero) noise
    for j in range(n):
        z[j] = Zs[j] + measurement_noise[row, j]
    for f in range(target.shape[0]):
        if not (start[f] <= t_step < end[f]):
            continue
        j = target[f]
        if kind[f] == BIAS:
            z[j] += value[f]
        elif kind[f] == DRIFT:
            z[j] += value[f] * (t - start[f])
        elif kind[f] == GAIN:
            z[j] *= value[f]
        elif kind[f] == NOISE:
            z[j] += value[f] * unit_noise[k, f]
        elif kind[f] == STUCK:
            if math.isnan(sensor_latch[f]):
                if not latch_now:
                    continue
                sensor_latch[f] = z[j]
            z[j] = sensor_latch[f]


@numba.njit(cache=True, fastmath=FAST, inline="always")
def _control_law(t, stage, h, z, Zs, Theta, W, S, dZ, orders, offsets, reference, p_last, gains,
                 basis, references, shared_basis, filter_offset, filter_order, eps_offset, sigma_offset,
                 fuzzy_inputs, memberships, scratch, error, u):
    """DAFFTTC for every subsystem at RK4 stage ``stage`` (node ``h`` after the sample): the
    control ``u`` (14)-(15), the rates of ``eps_hat`` and ``sigma`` (17)-(18) into ``dZ``, and the
    basis ``W[stage]`` and sliding variables ``S[stage]`` that define the rate of ``theta`` (16).

    Why ``theta`` has no stage state: its rate ``gamma s w(x)`` (16) does not depend on ``theta``,
    so the RK4 stage state ``theta_k + h k_(stage-1)`` only ever enters through
    ``w^T theta = w^T theta_k + h gamma s_(stage-1) (w^T w_(stage-1))`` — two dot products instead
    of forming, storing and reading a second copy of ``theta`` at every stage. With
    ``shared_basis`` (every subsystem has the same fuzzy inputs and sets, as in the paper) the
    firing strengths and ``w^T w_(stage-1)`` are computed once and serve every subsystem.
    """
    sources, n_inputs, n_sets, centers, inverse_widths, lower, upper = basis  # unmanaged views: free
    yd, yd_now, same_reference = references
    n_rules = Theta.shape[1]
    overlap = 0.0
    for i in range(orders.shape[0]):
        n = orders[i]
        off = offsets[i]
        if i == 0 or not same_reference[i]:  # subsystems tracking the same signal share it
            reference_derivatives(reference, i, t, n, yd)
        yd_now[i] = yd[0]
        for j in range(n):  # tracking error vector (5)-(7), from the measured state
            error[j] = yd[j] - z[off + j]
        s = sliding_variable(error, p_last, i, n)
        b = 0 if shared_basis else i
        w = W[stage, b]
        if i == 0 or not shared_basis:
            d = n_inputs[i]
            for j in range(d):  # fuzzy inputs: measured states, or the filtered control u_fi (A4)
                src = sources[i, j]
                fuzzy_inputs[j] = z[src] if src >= 0 else Zs[filter_offset + i * filter_order]
            normalized_memberships(fuzzy_inputs, d, centers, inverse_widths, n_sets, lower, upper, i,
                                   memberships)
            firing_strengths(memberships, d, n_sets, i, scratch, w)  # w_i(x), eq. (10)
        theta = Theta[i]
        fuzzy_output = 0.0
        if stage > 0 and (i == 0 or not shared_basis):
            # w^T theta and w^T w_(stage-1) in one pass over w
            w_previous = W[stage - 1, b]
            overlap = 0.0
            for r in range(n_rules):
                fuzzy_output += w[r] * theta[r]  # w_i^T theta_i, eq. (9), at the sample's theta
                overlap += w[r] * w_previous[r]
        else:
            for r in range(n_rules):
                fuzzy_output += w[r] * theta[r]
        if stage > 0:  # ... plus the RK4 stage increment of theta, h gamma s_(stage-1) w_(stage-1)
            fuzzy_output += h * gains[i, GAMMA] * S[stage - 1, i] * overlap
        S[stage, i] = s
        eps_hat = Zs[eps_offset + i]
        sigma = Zs[sigma_offset + i]
        u_r = robust_term(s, eps_hat, sigma, int(gains[i, ROBUST_KIND]), gains[i, BOUNDARY_WIDTH])  # (15)
        u[i] = fuzzy_output + u_r  # eq. (14)
        dZ[stage, eps_offset + i] = gains[i, ETA] * abs(s)  # eps_hat' = eta |s|, eq. (17)
        dZ[stage, sigma_offset + i] = -gains[i, DELTA0] * sigma  # sigma' = -delta0 sigma, eq. (18)


@numba.njit(cache=True, fastmath=FAST, inline="always")
def _theta_update(Theta, W, S, gains, shared_basis, weights):
    """``theta_i += gamma_i sum_j weights_j s_ij w_ij``: eq. (16) advanced by RK4 (``weights`` =
    ``dt/6 [1, 2, 2, 1]``) or by forward Euler (``[dt, 0, 0, 0]``)."""
    for i in range(Theta.shape[0]):
        b = 0 if shared_basis else i
        g = gains[i, GAMMA]
        a0, a1, a2, a3 = g * weights[0] * S[0, i], g * weights[1] * S[1, i], g * weights[2] * S[2, i], g * weights[3] * S[3, i]
        theta = Theta[i]
        w0, w1, w2, w3 = W[0, b], W[1, b], W[2, b], W[3, b]
        for r in range(Theta.shape[1]):
            theta[r] += a0 * w0[r] + a1 * w1[r] + a2 * w2[r] + a3 * w3[r]


@numba.njit(cache=True, inline="always")
def _apply_actuator_faults(t, t_step, Zs, n, u, target, start, end, rho_program, ubar_program, stuck,
                           ops, args, bounds, actuator_latch, latch_now, variables, stack, rho, ubar, ua):
    """``u^f = rho(x, t) u + ubar(x, t)`` (Table 1, eq. 3) for every actuator (A9 composition).

    Windows are tested at the step's start ``t_step`` (see :func:`_measure`); the expressions are
    evaluated at the stage time ``t`` and true state ``x``.
    """
    q = u.shape[0]
    variables[0] = t
    for j in range(n):
        variables[1 + j] = Zs[j]
    for i in range(q):
        variables[1 + n + i] = u[i]
        rho[i] = 1.0
        ubar[i] = 0.0
    for f in range(target.shape[0]):
        if not (start[f] <= t_step < end[f]):
            continue
        values = (1.0, 0.0)  # (rho_f, ubar_f)
        for which in range(2):  # one call site of the evaluator for both programs
            p = rho_program[f] if which == 0 else ubar_program[f]
            if p >= 0:
                value = evaluate_program(ops, args, bounds[p], bounds[p + 1], variables, stack)
                values = (value, values[1]) if which == 0 else (values[0], value)
        for i in range(q):
            if target[f] >= 0 and target[f] != i:
                continue
            if stuck[f]:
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
def _plant_and_filter(t, k, stage, Zs, n, plant_f, plant_params, orders, offsets, ua, u, disturbance,
                      filter_offset, filter_den, x_buffer, f_buffer, dZ):
    """Rates of the plant (1) with input ``ua`` and of the Butterworth filter (Fig. 1) fed ``u``."""
    for j in range(n):
        x_buffer[j] = Zs[j]
    plant_f(t, x_buffer, ua, plant_params, f_buffer)
    q = orders.shape[0]
    row = min(k, disturbance.shape[0] - 1)
    for i in range(q):
        off = offsets[i]
        for j in range(orders[i] - 1):
            dZ[stage, off + j] = Zs[off + j + 1]  # integrator chain of (1)
        dZ[stage, off + orders[i] - 1] = f_buffer[i] + disturbance[row, i]  # y_i^(n) = f_i(x, u_i) + d_i(t)
    nf = filter_den.shape[0]
    for i in range(q):  # u_fi = H_L(s) u_i in companion form
        base = filter_offset + i * nf
        acc = filter_den[0] * u[i]
        for j in range(nf):
            acc -= filter_den[j] * Zs[base + j]
        for j in range(nf - 1):
            dZ[stage, base + j] = Zs[base + j + 1]
        dZ[stage, base + nf - 1] = acc


@numba.njit(cache=True, fastmath=FAST, inline="always")
def _rk4_stage_state(Z, dZ, stage, h, count, Zs):
    """Stage state ``Zs = Z + h k_(stage-1)`` over the first ``count`` entries (``h = 0``: a copy)."""
    previous = max(stage - 1, 0)
    for r in range(count):
        Zs[r] = Z[r] + h * dZ[previous, r]


@numba.njit(cache=True, fastmath=FAST, inline="always")
def _rk4_update(Z, dZ, h, count):
    """``Z += h/6 (k1 + 2 k2 + 2 k3 + k4)`` over the first ``count`` entries."""
    c = h / 6.0
    for r in range(count):
        Z[r] += c * (dZ[0, r] + 2.0 * (dZ[1, r] + dZ[2, r]) + dZ[3, r])


# nogil: independent runs can share a process's threads (fuzzyftc.simulate_batch)
@numba.njit(cache=True, nogil=True, fastmath=FAST)
def closed_loop(plant_f, plant_params, orders, offsets, reference, p_last, gains, fuzzy, shared_basis,
                filter_den, actuator, programs, sensor, disturbance, measurement_noise,
                Z0, Theta0, sim, logs, log_every, metric_settings, metric_outputs, metric_inputs):
    """Run one closed-loop simulation; returns the number of valid samples.

    Parameters
    ----------
    plant_f : cfunc of ``PLANT_SIGNATURE``
        The plant's highest derivatives ``f_i(x, u)``.
    plant_params : (p,) float array
    orders, offsets : (q,) int arrays
        Subsystem orders and the index of ``x_i1`` in the state.
    reference : (q, 5) float array
        Packed reference signals (:mod:`fuzzyftc.references`).
    p_last : (q, n_max) float array
        ``P_i B_i``, the last column of the Lyapunov matrix (27).
    gains : (q, 5) float array
        ``gamma, eta, delta0, robust kind, boundary width``.
    fuzzy : tuple
        ``(sources, n_inputs, n_sets, centers, widths)``; a source ``>= 0`` is a measured state,
        ``-1`` the subsystem's filtered control. ``shared_basis``: all subsystems use one basis.
    filter_den : (n_f,) float array
        Butterworth denominator ``a_0 .. a_(n_f - 1)``.
    actuator, programs, sensor : tuples
        Packed faults (:mod:`fuzzyftc.faults`) and expression programs.
    disturbance : (steps + 1, q) or (1, q) float array
        ``d_i`` per sample period (one row: constant). ``measurement_noise``: ``(steps + 1, n)`` or ``(1, n)``.
    Z0 : float array
        Initial ``[x, filter, eps_hat, sigma]``. ``Theta0``: ``(q, N)`` initial rule conclusions.
    sim : tuple
        ``(dt, steps, mode, substeps, bound)``.
    logs : tuple
        ``(x, z, u, ua, uf, s, eps_hat, sigma, theta_norm)`` arrays, one row per logged sample.
    log_every : int
        Log samples ``0, log_every, 2 log_every, ...``; 0 logs nothing.
    metric_settings, metric_outputs, metric_inputs : float arrays
        Settings and accumulators of :func:`fuzzyftc.metrics.accumulate`.

    Returns
    -------
    int
        Samples computed; ``steps + 1`` unless the run diverged (a non-finite value, or a state
        beyond ``bound``), in which case the loop stops after the last good sample.
    """
    dt, steps, mode, substeps, bound = sim
    n = 0
    for i in range(orders.shape[0]):
        n += orders[i]
    q = orders.shape[0]
    size = Z0.shape[0]
    # state, stage buffers and work arrays, allocated once per run
    work = (
        Z0.copy(), Theta0.copy(), Z0.copy(),  # Z, Theta, and the stage state of Z
        np.zeros((4, size)),  # RK4 stage rates of Z
        np.zeros((4, Theta0.shape[0], Theta0.shape[1])), np.zeros((4, Theta0.shape[0])),  # stage w and s
        np.zeros(n), np.zeros(q), np.zeros(q), np.zeros(q), np.zeros(q),  # z, u, ua, rho, ubar
        np.zeros(q), np.zeros(q), np.zeros(n), np.zeros(q),  # e_true, eps_now, x_buffer, f_buffer
        np.zeros(orders.max()), np.zeros(orders.max()), np.zeros(fuzzy[0].shape[1]),  # error, yd, fuzzy inputs
        np.zeros((fuzzy[3].shape[1], fuzzy[3].shape[2])), np.zeros(1 + n + q), np.zeros(MAX_STACK),
        np.full((actuator[0].shape[0], q), np.nan), np.full(sensor[0].shape[0], np.nan),  # stuck latches
        np.zeros(fuzzy[2].shape), np.zeros(fuzzy[2].shape),  # clip bounds of the fuzzy inputs
        1.0 / fuzzy[4], np.zeros(Theta0.shape[1]),  # inverse widths; scratch of the firing strengths
        np.zeros(q), np.zeros(q, dtype=np.bool_),  # y_d at the stage; "same signal as the previous"
    )
    # the work arrays stay alive until _integrate returns: its unmanaged views are safe
    return _integrate(plant_f, plant_params, orders, offsets, reference, p_last, gains, fuzzy, shared_basis,
                      filter_den, actuator, programs, sensor, disturbance, measurement_noise, sim, logs,
                      log_every, metric_settings, metric_outputs, metric_inputs, work)


@numba.njit(cache=True, fastmath=FAST)
def _integrate(plant_f, plant_params, orders, offsets, reference, p_last, gains, fuzzy, shared_basis,
               filter_den, actuator, programs, sensor, disturbance, measurement_noise, sim, logs,
               log_every, metric_settings, metric_outputs, metric_inputs, work):
    """The time loop of :func:`closed_loop`, on unmanaged views of every array (see
    :mod:`fuzzyftc.simulation.unmanaged`: the caller holds all of them for the whole call)."""
    dt, steps, mode, substeps, bound = sim
    plant_params, orders, offsets = unmanaged(plant_params), unmanaged(orders), unmanaged(offsets)
    reference, p_last, gains = unmanaged(reference), unmanaged(p_last), unmanaged(gains)
    filter_den = unmanaged(filter_den)
    disturbance, measurement_noise = unmanaged(disturbance), unmanaged(measurement_noise)
    metric_settings = unmanaged(metric_settings)
    metric_outputs, metric_inputs = unmanaged(metric_outputs), unmanaged(metric_inputs)
    sources, n_inputs, n_sets = unmanaged(fuzzy[0]), unmanaged(fuzzy[1]), unmanaged(fuzzy[2])
    centers, widths = unmanaged(fuzzy[3]), unmanaged(fuzzy[4])
    fault_target, fault_start, fault_end = unmanaged(actuator[0]), unmanaged(actuator[1]), unmanaged(actuator[2])
    fault_rho, fault_ubar, fault_stuck = unmanaged(actuator[3]), unmanaged(actuator[4]), unmanaged(actuator[5])
    ops, args, bounds = unmanaged(programs[0]), unmanaged(programs[1]), unmanaged(programs[2])
    sensor_target, sensor_kind, sensor_start = unmanaged(sensor[0]), unmanaged(sensor[1]), unmanaged(sensor[2])
    sensor_end, sensor_value, sensor_noise = unmanaged(sensor[3]), unmanaged(sensor[4]), unmanaged(sensor[5])
    log_x, log_z, log_u = unmanaged(logs[0]), unmanaged(logs[1]), unmanaged(logs[2])
    log_ua, log_uf, log_s = unmanaged(logs[3]), unmanaged(logs[4]), unmanaged(logs[5])
    log_eps, log_sigma, log_theta = unmanaged(logs[6]), unmanaged(logs[7]), unmanaged(logs[8])
    Z, Theta, Zs = unmanaged(work[0]), unmanaged(work[1]), unmanaged(work[2])
    dZ, W, S = unmanaged(work[3]), unmanaged(work[4]), unmanaged(work[5])
    z, u, ua, rho, ubar = (unmanaged(work[6]), unmanaged(work[7]), unmanaged(work[8]), unmanaged(work[9]),
                           unmanaged(work[10]))
    e_true, eps_now, x_buffer, f_buffer = unmanaged(work[11]), unmanaged(work[12]), unmanaged(work[13]), unmanaged(work[14])
    error, yd, fuzzy_inputs = unmanaged(work[15]), unmanaged(work[16]), unmanaged(work[17])
    memberships, variables, stack = unmanaged(work[18]), unmanaged(work[19]), unmanaged(work[20])
    actuator_latch, sensor_latch = unmanaged(work[21]), unmanaged(work[22])
    lower, upper = unmanaged(work[23]), unmanaged(work[24])
    inverse_widths, scratch = unmanaged(work[25]), unmanaged(work[26])
    yd_now, same_reference = unmanaged(work[27]), unmanaged(work[28])
    for i in range(1, orders.shape[0]):
        same_reference[i] = orders[i] == orders[i - 1]
        for c in range(reference.shape[1]):
            same_reference[i] = same_reference[i] and reference[i, c] == reference[i - 1, c]
    references = (yd, yd_now, same_reference)
    clip_bounds(centers, widths, n_sets, lower, upper)
    # (Python compiles a call of more than 30 arguments to f(*args), which Numba cannot inline)
    basis = (sources, n_inputs, n_sets, centers, inverse_widths, lower, upper)

    n = x_buffer.shape[0]
    q = orders.shape[0]
    nf = filter_den.shape[0]
    filter_offset = n
    eps_offset = n + q * nf
    sigma_offset = eps_offset + q
    size = Z.shape[0]
    # sampled mode integrates plant and filter by RK4, the adaptive states by Euler
    n_rk = size if mode == CONTINUOUS else n + q * nf
    rk4_weights = (dt / 6.0, dt / 3.0, dt / 3.0, dt / 6.0)
    euler_weights = (dt, 0.0, 0.0, 0.0)

    for k in range(steps + 1):
        t = k * dt
        # stages 0-3 of RK4 (continuous) or the one control evaluation of the sample (sampled)
        for stage in range(4 if mode == CONTINUOUS else 1):
            h = RK4_NODES[stage] * dt
            ts = t + h
            if stage == 0:  # the sample itself
                Zc = Z
            else:
                _rk4_stage_state(Z, dZ, stage, h, size, Zs)
                Zc = Zs
            latch = stage == 0  # stuck faults latch at the sample itself
            _measure(ts, t, k, Zc, n, sensor_target, sensor_kind, sensor_start, sensor_end, sensor_value,
                     sensor_noise, measurement_noise, sensor_latch, latch, z)
            _control_law(ts, stage, h, z, Zc, Theta, W, S, dZ, orders, offsets, reference, p_last, gains,
                         basis, references, shared_basis, filter_offset, nf, eps_offset, sigma_offset,
                         fuzzy_inputs, memberships, scratch, error, u)
            _apply_actuator_faults(ts, t, Zc, n, u, fault_target, fault_start, fault_end, fault_rho,
                                   fault_ubar, fault_stuck, ops, args, bounds, actuator_latch, latch,
                                   variables, stack, rho, ubar, ua)
            _plant_and_filter(ts, k, stage, Zc, n, plant_f, plant_params, orders, offsets, ua, u,
                              disturbance, filter_offset, filter_den, x_buffer, f_buffer, dZ)
            if stage == 0:  # the sample: check, measure, log
                for i in range(q):
                    if not (math.isfinite(u[i]) and math.isfinite(ua[i])):
                        return k
                    e_true[i] = yd_now[i] - Z[offsets[i]]  # e_i (5), from the true output
                    eps_now[i] = Z[eps_offset + i]
                accumulate(k, t, e_true, u, ua, eps_now, metric_settings, metric_outputs, metric_inputs)
                if log_every > 0 and k % log_every == 0:
                    row = k // log_every
                    for j in range(n):
                        log_x[row, j] = Z[j]
                        log_z[row, j] = z[j]
                    for i in range(q):
                        log_u[row, i] = u[i]
                        log_ua[row, i] = ua[i]
                        log_uf[row, i] = Z[filter_offset + i * nf]
                        log_s[row, i] = S[0, i]
                        log_eps[row, i] = Z[eps_offset + i]
                        log_sigma[row, i] = Z[sigma_offset + i]
                        norm = 0.0
                        for r in range(Theta.shape[1]):
                            norm += Theta[i, r] * Theta[i, r]
                        log_theta[row, i] = math.sqrt(norm)
                if k == steps:
                    return steps + 1

        if mode == CONTINUOUS:
            _rk4_update(Z, dZ, dt, size)
            _theta_update(Theta, W, S, gains, shared_basis, rk4_weights)
        else:
            # zero-order hold of u; adaptive laws (16)-(18) by forward Euler from the sample's rates
            for r in range(n_rk, size):
                Z[r] += dt * dZ[0, r]
            _theta_update(Theta, W, S, gains, shared_basis, euler_weights)
            h_sub = dt / substeps
            for sub in range(substeps):
                for stage in range(4):
                    h = RK4_NODES[stage] * h_sub
                    ts = t + sub * h_sub + h
                    _rk4_stage_state(Z, dZ, stage, h, n_rk, Zs)
                    _apply_actuator_faults(ts, t, Zs, n, u, fault_target, fault_start, fault_end, fault_rho,
                                           fault_ubar, fault_stuck, ops, args, bounds, actuator_latch,
                                           False, variables, stack, rho, ubar, ua)
                    _plant_and_filter(ts, k, stage, Zs, n, plant_f, plant_params, orders, offsets, ua,
                                      u, disturbance, filter_offset, filter_den, x_buffer, f_buffer, dZ)
                _rk4_update(Z, dZ, h_sub, n_rk)

        # divergence: theta, eps_hat and sigma enter u, which is checked at every sample
        for j in range(n):
            if not (abs(Z[j]) <= bound):  # also catches nan
                return k + 1
    return steps + 1

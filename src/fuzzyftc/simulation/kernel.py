"""The compiled closed loop: plant, faults, disturbance, fuzzy basis, DAFFTTC, filter, RK4, logging.

One call of :func:`closed_loop` runs one whole simulation with no Python in its loop. Everything
it needs arrives as preallocated arrays (QuantEcon style): validation, seeding, random draws and
allocation are done by :mod:`fuzzyftc.simulation.engine`.

The loop integrates one state vector ``Z`` laid out as::

    Z = [ x (n states) | filter states (q * n_f) | theta_1 | ... | theta_q | eps_hat (q) | sigma (q) ]

Modes (ambiguity A12):

``continuous`` (0, default)
    ``Z`` integrated by classical fixed-step RK4 of step ``dt``; the measurement, the control law
    (14)-(15), the faults and the plant are evaluated at each of the four stages, as a fixed-step
    ode4 run of the paper's Simulink-style diagram does. Disturbance and noise are held over a step.
``sampled`` (1)
    The control law is evaluated once per ``dt`` and held (zero-order hold); the adaptive laws
    (16)-(18) advance by forward Euler; plant and filter by RK4 with ``substeps`` per ``dt``.

Sample ``k`` of the log holds the state at ``t_k = k dt`` and the control evaluated there.
"""

from __future__ import annotations

import math

import numba
import numpy as np

from ..controllers.daffttc import robust_term, sliding_variable
from ..faults.expressions import MAX_STACK, evaluate_program
from ..faults.sensor import BIAS, DRIFT, GAIN, NOISE, STUCK
from ..fuzzy.basis import firing_strengths, normalized_memberships
from ..references import reference_derivative

CONTINUOUS, SAMPLED = 0, 1
MODES = ("continuous", "sampled")
# columns of the controller gains array, one row per subsystem
GAMMA, ETA, DELTA0, ROBUST_KIND, BOUNDARY_WIDTH = range(5)


@numba.njit(cache=True)
def _measure(t, t_step, k, x, sensor, measurement_noise, sensor_latch, latch_now, z):
    """Measured state ``z``: the true state plus noise, then the active sensor faults (A6, A10).

    A fault is active over a whole step when the step's start ``t_step = t_k`` is in its window, so
    that no RK4 stage of the step before the onset sees it (a fault starts at the first sample
    ``t_k >= start``, like the latching of ``stuck`` faults); ``t`` is the stage time.
    """
    target, kind, start, end, value, unit_noise = sensor
    for j in range(z.shape[0]):
        z[j] = x[j] + measurement_noise[k, j]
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


@numba.njit(cache=True)
def _control_law(t, z, Zs, orders, offsets, reference, p_last, gains, fuzzy, filter_offset,
                 filter_order, theta_offsets, eps_offset, sigma_offset,
                 fuzzy_inputs, memberships, w, error, u, s_out, dZ):
    """DAFFTTC for every subsystem: ``u`` (14)-(15) and the adaptive derivatives (16)-(18) into ``dZ``."""
    sources, n_inputs, n_sets, centers, widths = fuzzy
    q = orders.shape[0]
    for i in range(q):
        n = orders[i]
        off = offsets[i]
        for j in range(n):  # tracking error vector (5)-(7), from the measured state
            error[j] = reference_derivative(reference[i], t, j) - z[off + j]
        s = sliding_variable(error, p_last[i], n)
        d = n_inputs[i]
        for j in range(d):  # fuzzy inputs: measured states, or the filtered control u_fi (A4)
            src = sources[i, j]
            fuzzy_inputs[j] = z[src] if src >= 0 else Zs[filter_offset + i * filter_order]
        normalized_memberships(fuzzy_inputs[:d], centers[i], widths[i], n_sets[i, :d], memberships)
        t0 = theta_offsets[i]
        n_rules = theta_offsets[i + 1] - t0
        firing_strengths(memberships, n_sets[i, :d], w[:n_rules])  # w_i(x), eq. (10)
        gamma = gains[i, GAMMA]
        fuzzy_output = 0.0
        for r in range(n_rules):
            fuzzy_output += w[r] * Zs[t0 + r]  # w_i^T theta_i, eq. (9)
            dZ[t0 + r] = gamma * s * w[r]  # theta_i' = gamma s w_i, eq. (16)
        eps_hat = Zs[eps_offset + i]
        sigma = Zs[sigma_offset + i]
        u_r = robust_term(s, eps_hat, sigma, int(gains[i, ROBUST_KIND]), gains[i, BOUNDARY_WIDTH])  # (15)
        u[i] = fuzzy_output + u_r  # eq. (14)
        dZ[eps_offset + i] = gains[i, ETA] * abs(s)  # eps_hat' = eta |s|, eq. (17)
        dZ[sigma_offset + i] = -gains[i, DELTA0] * sigma  # sigma' = -delta0 sigma, eq. (18)
        s_out[i] = s


@numba.njit(cache=True)
def _apply_actuator_faults(t, t_step, x, u, actuator, programs, actuator_latch, latch_now,
                           variables, stack, rho, ubar, ua):
    """``u^f = rho(x, t) u + ubar(x, t)`` (Table 1, eq. 3) for every actuator (A9 composition).

    Windows are tested at the step's start ``t_step`` (see :func:`_measure`); the expressions are
    evaluated at the stage time ``t`` and state ``x``.
    """
    target, start, end, rho_program, ubar_program, stuck = actuator
    ops, args, bounds = programs
    n = x.shape[0]
    q = u.shape[0]
    variables[0] = t
    for j in range(n):
        variables[1 + j] = x[j]
    for i in range(q):
        variables[1 + n + i] = u[i]
        rho[i] = 1.0
        ubar[i] = 0.0
    for f in range(target.shape[0]):
        if not (start[f] <= t_step < end[f]):
            continue
        rho_f = 1.0
        ubar_f = 0.0
        if rho_program[f] >= 0:
            p = rho_program[f]
            rho_f = evaluate_program(ops, args, bounds[p], bounds[p + 1], variables, stack)
        if ubar_program[f] >= 0:
            p = ubar_program[f]
            ubar_f = evaluate_program(ops, args, bounds[p], bounds[p + 1], variables, stack)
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
            rho[i] *= rho_f
            ubar[i] += ubar_f
    for i in range(q):
        ua[i] = rho[i] * u[i] + ubar[i]


@numba.njit(cache=True)
def _plant_and_filter(t, k, Zs, plant_f, plant_params, orders, offsets, ua, u, disturbance,
                      filter_offset, filter_den, x_buffer, f_buffer, dZ):
    """Derivatives of the plant (1) with input ``ua`` and of the Butterworth filter (Fig. 1) fed ``u``."""
    n = x_buffer.shape[0]
    for j in range(n):
        x_buffer[j] = Zs[j]
    plant_f(t, x_buffer, ua, plant_params, f_buffer)
    q = orders.shape[0]
    for i in range(q):
        off = offsets[i]
        for j in range(orders[i] - 1):
            dZ[off + j] = Zs[off + j + 1]  # integrator chain of (1)
        dZ[off + orders[i] - 1] = f_buffer[i] + disturbance[k, i]  # y_i^(n) = f_i(x, u_i) + d_i(t)
    nf = filter_den.shape[0]
    for i in range(q):  # u_fi = H_L(s) u_i in companion form
        base = filter_offset + i * nf
        acc = filter_den[0] * u[i]
        for j in range(nf):
            acc -= filter_den[j] * Zs[base + j]
        for j in range(nf - 1):
            dZ[base + j] = Zs[base + j + 1]
        dZ[base + nf - 1] = acc


# nogil: independent runs can share a process's threads (see fuzzyftc.studies.run_many)
@numba.njit(cache=True, nogil=True)
def closed_loop(plant_f, plant_params, orders, offsets, reference, p_last, gains, fuzzy,
                filter_den, actuator, programs, sensor, disturbance, measurement_noise,
                Z0, theta_offsets, sim, logs):
    """Run one closed-loop simulation; returns the number of valid samples written to ``logs``.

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
        ``-1`` the subsystem's filtered control.
    filter_den : (n_f,) float array
        Butterworth denominator ``a_0 .. a_(n_f - 1)``.
    actuator, programs, sensor : tuples
        Packed faults (:mod:`fuzzyftc.faults`) and expression programs.
    disturbance : (steps + 1, q) float array
        ``d_i`` per sample period. ``measurement_noise``: ``(steps + 1, n)``.
    Z0 : float array
        Initial full state. ``theta_offsets``: ``(q + 1,)`` start of each ``theta_i`` in ``Z``.
    sim : tuple
        ``(dt, steps, mode, substeps, bound)``.
    logs : tuple
        ``(x, z, u, ua, uf, s, eps_hat, sigma, theta_norm)`` arrays with ``steps + 1`` rows.

    Returns
    -------
    int
        Samples written; ``steps + 1`` unless the run diverged (a non-finite value, or a state
        beyond ``bound``), in which case the loop stops after the last good sample.
    """
    dt, steps, mode, substeps, bound = sim
    log_x, log_z, log_u, log_ua, log_uf, log_s, log_eps, log_sigma, log_theta = logs
    n = log_x.shape[1]
    q = orders.shape[0]
    nf = filter_den.shape[0]
    filter_offset = n
    eps_offset = theta_offsets[q]
    sigma_offset = eps_offset + q
    size = Z0.shape[0]
    # integrated by RK4 in sampled mode: plant and filter only
    n_rk = size if mode == CONTINUOUS else n + q * nf

    # work arrays, allocated once
    Z = Z0.copy()
    Zs = Z0.copy()
    stages = np.zeros((4, size))
    z = np.zeros(n)
    u = np.zeros(q)
    u_hold = np.zeros(q)
    ua = np.zeros(q)
    rho = np.zeros(q)
    ubar = np.zeros(q)
    s = np.zeros(q)
    x_buffer = np.zeros(n)
    f_buffer = np.zeros(q)
    error = np.zeros(orders.max())
    sources = fuzzy[0]
    fuzzy_inputs = np.zeros(sources.shape[1])
    memberships = np.zeros((fuzzy[3].shape[1], fuzzy[3].shape[2]))
    max_rules = 0
    for i in range(q):
        max_rules = max(max_rules, theta_offsets[i + 1] - theta_offsets[i])
    w = np.zeros(max_rules)
    variables = np.zeros(1 + n + q)
    stack = np.zeros(MAX_STACK)
    actuator_latch = np.full((actuator[0].shape[0], q), np.nan)
    sensor_latch = np.full(sensor[0].shape[0], np.nan)
    rk_weights = (1.0, 2.0, 2.0, 1.0)
    rk_nodes = (0.0, 0.5, 0.5, 1.0)

    for k in range(steps + 1):
        t = k * dt
        # stage 1 at (t_k, Z_k): the sample we log, and where stuck faults latch
        dZ = stages[0]
        _measure(t, t, k, Z, sensor, measurement_noise, sensor_latch, True, z)
        _control_law(t, z, Z, orders, offsets, reference, p_last, gains, fuzzy, filter_offset, nf,
                     theta_offsets, eps_offset, sigma_offset, fuzzy_inputs, memberships, w, error,
                     u, s, dZ)
        _apply_actuator_faults(t, t, Z[:n], u, actuator, programs, actuator_latch, True,
                               variables, stack, rho, ubar, ua)
        _plant_and_filter(t, k, Z, plant_f, plant_params, orders, offsets, ua, u, disturbance,
                          filter_offset, filter_den, x_buffer, f_buffer, dZ)

        finite = True
        for i in range(q):
            if not (math.isfinite(u[i]) and math.isfinite(ua[i])):
                finite = False
        if not finite:
            return k
        for j in range(n):
            log_x[k, j] = Z[j]
            log_z[k, j] = z[j]
        for i in range(q):
            log_u[k, i] = u[i]
            log_ua[k, i] = ua[i]
            log_uf[k, i] = Z[filter_offset + i * nf]
            log_s[k, i] = s[i]
            log_eps[k, i] = Z[eps_offset + i]
            log_sigma[k, i] = Z[sigma_offset + i]
            norm = 0.0
            for r in range(theta_offsets[i], theta_offsets[i + 1]):
                norm += Z[r] * Z[r]
            log_theta[k, i] = math.sqrt(norm)
        if k == steps:
            break

        if mode == CONTINUOUS:
            for stage in range(1, 4):
                ts = t + rk_nodes[stage] * dt
                h = rk_nodes[stage] * dt
                previous = stages[stage - 1]
                for r in range(size):
                    Zs[r] = Z[r] + h * previous[r]
                dZ = stages[stage]
                _measure(ts, t, k, Zs, sensor, measurement_noise, sensor_latch, False, z)
                _control_law(ts, z, Zs, orders, offsets, reference, p_last, gains, fuzzy,
                             filter_offset, nf, theta_offsets, eps_offset, sigma_offset,
                             fuzzy_inputs, memberships, w, error, u, s, dZ)
                _apply_actuator_faults(ts, t, Zs[:n], u, actuator, programs, actuator_latch, False,
                                       variables, stack, rho, ubar, ua)
                _plant_and_filter(ts, k, Zs, plant_f, plant_params, orders, offsets, ua, u,
                                  disturbance, filter_offset, filter_den, x_buffer, f_buffer, dZ)
            for r in range(size):
                Z[r] += dt / 6.0 * (stages[0][r] + 2.0 * stages[1][r] + 2.0 * stages[2][r] + stages[3][r])
        else:
            # zero-order hold of the command; adaptive laws (16)-(18) by forward Euler
            for i in range(q):
                u_hold[i] = u[i]
            for r in range(n_rk, size):
                Z[r] += dt * stages[0][r]
            h_sub = dt / substeps
            for sub in range(substeps):
                t_sub = t + sub * h_sub
                for stage in range(4):
                    ts = t_sub + rk_nodes[stage] * h_sub
                    h = rk_nodes[stage] * h_sub
                    for r in range(n_rk):
                        Zs[r] = Z[r] + (h * stages[stage - 1][r] if stage > 0 else 0.0)
                    dZ = stages[stage]
                    _apply_actuator_faults(ts, t, Zs[:n], u_hold, actuator, programs, actuator_latch,
                                           False, variables, stack, rho, ubar, ua)
                    _plant_and_filter(ts, k, Zs, plant_f, plant_params, orders, offsets, ua,
                                      u_hold, disturbance, filter_offset, filter_den, x_buffer,
                                      f_buffer, dZ)
                for r in range(n_rk):
                    Z[r] += h_sub / 6.0 * (stages[0][r] + 2.0 * stages[1][r] + 2.0 * stages[2][r] + stages[3][r])

        for r in range(size):
            if not math.isfinite(Z[r]):
                return k + 1
        for j in range(n):
            if abs(Z[j]) > bound:
                return k + 1
    return steps + 1

"""The public entry: validate (already done by the scenario), seed, allocate, run the kernel.

:func:`simulate` turns a resolved :class:`~fuzzyftc.scenarios.Scenario` into the flat arrays of
:func:`~fuzzyftc.simulation.kernel.closed_loop`, draws every random number up front from the
scenario's seed, runs the compiled loop once and wraps its logs in a
:class:`~fuzzyftc.simulation.result.SimulationResult`.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import TYPE_CHECKING

import numpy as np

from ..controllers.daffttc import ROBUST_TERMS, lyapunov_matrix
from ..faults.actuator import ALL_TARGETS, ActuatorFault, pack_actuator_faults
from ..faults.disturbance import gaussian_samples
from ..faults.expressions import ProgramTable, compile_expression
from ..faults.sensor import SensorFault, pack_sensor_faults
from ..filters.butterworth import ButterworthFilter
from ..plants import Plant, get_plant
from ..references import KINDS as REFERENCE_KINDS
from .kernel import MODES, closed_loop
from .result import LOG_FIELDS, SimulationResult

if TYPE_CHECKING:  # pragma: no cover
    from ..scenarios.model import Scenario


@dataclass
class CompiledScenario:
    """Everything the kernel takes for one scenario, plus what the result needs to be read."""

    scenario: "Scenario"
    plant: Plant
    args: tuple
    theta_offsets: np.ndarray
    reference: np.ndarray
    disturbance: np.ndarray
    steps: int


def _expression_names(plant: Plant) -> tuple[dict, dict]:
    """Variables of fault expressions: ``t``, the state names, the input names (kernel order)."""
    names = {"t": 0}
    names.update({s: 1 + j for j, s in enumerate(plant.state_names)})
    names.update({u: 1 + plant.n_states + i for i, u in enumerate(plant.input_names)})
    indexed = {"x": (1, plant.n_states), "u": (1 + plant.n_states, plant.q)}
    return names, indexed


def _per_item(value, count) -> list:
    return list(value) if isinstance(value, list) else [value] * count


def _actuator_faults(scenario: "Scenario", plant: Plant) -> list[ActuatorFault]:
    names, indexed = _expression_names(plant)

    def program(value):
        return compile_expression(value, names, indexed)

    faults = []
    for cfg in scenario.faults:
        target = ALL_TARGETS if cfg.target == "all" else plant.input_names.index(cfg.target)
        end = np.inf if cfg.end is None else cfg.end
        rho = ubar = None
        stuck = False
        if cfg.kind == "bias":
            ubar = program(cfg.value)
        elif cfg.kind == "drift":  # A8: rate * t, or rate * (t - start)
            ubar = program(f"{cfg.rate!r} * t" if cfg.origin == "absolute" else f"{cfg.rate!r} * (t - {cfg.start!r})")
        elif cfg.kind == "loss_of_accuracy":
            ubar = program(cfg.ubar)
        elif cfg.kind == "loss_of_effectiveness":
            rho = program(cfg.rho)
        elif cfg.kind == "total_loss":
            rho = program(0.0)
        elif cfg.kind == "stuck":
            stuck = True
        else:  # generic
            rho = None if cfg.rho is None else program(cfg.rho)
            ubar = None if cfg.ubar is None else program(cfg.ubar)
        faults.append(ActuatorFault(cfg.kind, target, cfg.start, end, rho, ubar, stuck))
    return faults


def _sensor_faults(scenario: "Scenario", plant: Plant) -> list[SensorFault]:
    faults = []
    for cfg in scenario.sensor_faults:
        targets = range(plant.n_states) if cfg.target == "all" else [plant.state_names.index(cfg.target)]
        end = np.inf if cfg.end is None else cfg.end
        faults.extend(SensorFault(cfg.kind, j, cfg.start, end, cfg.value) for j in targets)
    return faults


def _fuzzy_layout(scenario: "Scenario", plant: Plant):
    """Per-subsystem fuzzy inputs and sets, padded to common shapes."""
    fz = scenario.fuzzy
    sources = [plant.state_names.index(name) for name in fz.states]
    centers = list(fz.centers)
    widths = list(fz.widths)
    if fz.inputs == "state+filtered":  # A4: the subsystem's own filtered control u_fi
        sources.append(-1)
        centers.append(fz.filtered_centers)
        widths.append(fz.filtered_widths)
    q, d = plant.q, len(sources)
    m_max = max(len(c) for c in centers)
    src = np.tile(np.asarray(sources, np.int64), (q, 1))
    n_inputs = np.full(q, d, np.int64)
    n_sets = np.tile(np.asarray([len(c) for c in centers], np.int64), (q, 1))
    c_arr = np.zeros((q, d, m_max))
    s_arr = np.ones((q, d, m_max))
    for j, (c, s) in enumerate(zip(centers, widths)):
        c_arr[:, j, : len(c)] = c
        s_arr[:, j, : len(s)] = s
    n_rules = np.prod(n_sets, axis=1)
    theta_offsets = np.concatenate([[0], np.cumsum(n_rules)]).astype(np.int64)
    return (src, n_inputs, n_sets, c_arr, s_arr), theta_offsets


def compile_scenario(scenario: "Scenario") -> CompiledScenario:
    """Build the kernel's arguments for ``scenario`` (deterministic given its seed)."""
    plant = get_plant(scenario.plant.name)
    q, n = plant.q, plant.n_states
    steps = scenario.sim.steps
    params = plant.pack_params(scenario.plant.params)
    orders = np.asarray(plant.orders, np.int64)
    offsets = np.asarray(plant.offsets, np.int64)
    x0 = np.array([compile_expression(v, {})(np.zeros(1)) for v in scenario.plant.x0])

    ref = scenario.reference
    kinds = _per_item(ref.kind, q)
    reference = np.column_stack([
        [REFERENCE_KINDS.index(k) for k in kinds],
        _per_item(ref.amplitude, q), _per_item(ref.frequency, q),
        _per_item(ref.phase, q), _per_item(ref.offset, q),
    ]).astype(np.float64)

    ctrl = scenario.controller
    Ks, Qs = ctrl.per_subsystem(q)
    p_last = np.zeros((q, int(orders.max())))
    for i, (K, Q) in enumerate(zip(Ks, Qs)):
        P = lyapunov_matrix(K, Q)  # eq. (27)
        p_last[i, : orders[i]] = P[:, -1]  # P_i B_i
    gains = np.tile([ctrl.gamma, ctrl.eta, ctrl.delta0, ROBUST_TERMS.index(ctrl.robust_term),
                     ctrl.boundary_width], (q, 1)).astype(np.float64)

    fuzzy, theta_offsets = _fuzzy_layout(scenario, plant)
    filt = ButterworthFilter(scenario.filter.order, scenario.filter.cutoff)
    filter_den = filt.denominator()
    nf = filt.order

    table = ProgramTable()
    actuator = pack_actuator_faults(_actuator_faults(scenario, plant), table)
    actuator_args = (actuator["target"], actuator["start"], actuator["end"], actuator["rho"],
                     actuator["ubar"], actuator["stuck"])
    sensor_list = _sensor_faults(scenario, plant)
    sensor = pack_sensor_faults(sensor_list)

    # independent streams, so that switching one noise source on does not shift the others
    streams = [np.random.default_rng(s) for s in np.random.SeedSequence(scenario.seed).spawn(3)]
    dist_cfg = scenario.disturbance
    if dist_cfg.kind == "gaussian":
        disturbance = gaussian_samples(streams[0], steps + 1, _per_item(dist_cfg.mean, q),
                                       _per_item(dist_cfg.variance, q), dist_cfg.clip or np.inf)
    else:
        disturbance = np.zeros((steps + 1, q))
    noise_cfg = scenario.measurement_noise
    measurement_noise = gaussian_samples(streams[1], steps + 1, _per_item(noise_cfg.mean, n),
                                         _per_item(noise_cfg.variance, n), noise_cfg.clip or np.inf)
    unit_noise = (streams[2].standard_normal((steps + 1, len(sensor_list)))
                  if any(f.kind == "noise" for f in sensor_list) else np.zeros((steps + 1, len(sensor_list))))
    sensor_args = (sensor["target"], sensor["kind"], sensor["start"], sensor["end"], sensor["value"], unit_noise)

    Z0 = np.concatenate([
        x0, np.zeros(q * nf), np.full(theta_offsets[-1], ctrl.theta0),
        np.full(q, ctrl.eps_hat0), np.full(q, ctrl.sigma0),
    ])
    sim = (float(scenario.sim.dt), int(steps), MODES.index(scenario.sim.mode), int(scenario.sim.substeps),
           float(scenario.sim.divergence_bound))
    args = (plant.dynamics, params, orders, offsets, reference, p_last, gains, fuzzy, filter_den,
            actuator_args, table.arrays(), sensor_args, disturbance, measurement_noise, Z0,
            theta_offsets + n + q * nf, sim)
    return CompiledScenario(scenario, plant, args, theta_offsets, reference, disturbance, steps)


def allocate_logs(steps: int, n: int, q: int) -> tuple:
    """Preallocated log arrays in the kernel's order (see ``LOG_FIELDS``)."""
    widths = {"x": n, "z": n}
    return tuple(np.full((steps + 1, widths.get(name, q)), np.nan) for name in LOG_FIELDS)


def simulate(scenario: "Scenario") -> SimulationResult:
    """Run one closed-loop simulation of ``scenario``.

    Parameters
    ----------
    scenario : Scenario
        From :func:`fuzzyftc.load_scenario` (validated and resolved).

    Returns
    -------
    SimulationResult
        Logs at every sample ``t_k = k dt``. If the run diverged it holds the samples up to the
        last finite one, and ``diverged_at`` says when (``result.metrics()`` marks it too).
    """
    compiled = compile_scenario(scenario)
    logs = allocate_logs(compiled.steps, compiled.plant.n_states, compiled.plant.q)
    n_valid = int(closed_loop(*compiled.args, logs))
    return SimulationResult.from_logs(compiled, logs, n_valid)

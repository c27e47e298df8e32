"""The public entries: validate (already done by the scenario), seed, allocate, run the kernel.

:func:`simulate` turns a resolved :class:`~fuzzyftc.scenarios.Scenario` into the flat arrays of
:func:`~fuzzyftc.simulation.kernel.closed_loop`, draws every random number up front from the
scenario's seed, runs the compiled loop once and wraps its logs in a
:class:`~fuzzyftc.simulation.result.SimulationResult`. :func:`simulate_batch` does the same for
many scenarios on a pool of threads (the kernel releases the GIL), keeping full trajectories,
decimated ones, or metrics only.
"""

from __future__ import annotations

import functools
import os
from concurrent.futures import ThreadPoolExecutor
from dataclasses import dataclass
from typing import TYPE_CHECKING, Callable, Literal, Sequence

import numpy as np

from ..controllers.daffttc import ROBUST_TERMS, lyapunov_matrix
from ..faults.actuator import ALL_TARGETS, ActuatorFault, pack_actuator_faults
from ..faults.disturbance import gaussian_samples
from ..faults.expressions import ProgramTable, compile_expression
from ..faults.sensor import SensorFault, pack_sensor_faults
from ..filters.butterworth import ButterworthFilter
from ..plants import Plant, get_plant
from ..references import KINDS as REFERENCE_KINDS
from ..metrics import BAND, FAULT_TIME, LAST_QUARTER_START, new_accumulators
from .kernel import MODES, closed_loop
from .result import LOG_FIELDS, RunSummary, SimulationResult

if TYPE_CHECKING:  # pragma: no cover
    from ..scenarios.model import Scenario


@dataclass
class CompiledScenario:
    """Everything the kernel takes for one scenario, plus what the result needs to be read."""

    scenario: "Scenario"
    plant: Plant
    args: tuple
    reference: np.ndarray
    disturbance: np.ndarray
    steps: int
    metric_settings: np.ndarray


def _per_item(value, count) -> list:
    return list(value) if isinstance(value, list) else [value] * count


@functools.lru_cache(maxsize=4096)
def _cached_program(source, state_names: tuple, input_names: tuple):
    # pure in its arguments; batches compile the same few expressions thousands of times
    names = {"t": 0, **{s: 1 + j for j, s in enumerate(state_names)},
             **{u: 1 + len(state_names) + i for i, u in enumerate(input_names)}}
    indexed = {"x": (1, len(state_names)), "u": (1 + len(state_names), len(input_names))}
    return compile_expression(source, names, indexed)


@functools.lru_cache(maxsize=1024)
def _cached_constant(source: str) -> float:
    return compile_expression(source, {})(np.zeros(1))


@functools.lru_cache(maxsize=1024)
def _cached_p_last(K: tuple, Q) -> np.ndarray:
    """``P B`` of eq. (27) for one subsystem (``Q`` a number or a tuple of rows)."""
    P = lyapunov_matrix(list(K), np.asarray(Q, dtype=float))
    return P[:, -1].copy()


@functools.lru_cache(maxsize=64)
def _cached_filter_denominator(order: int, cutoff: float) -> np.ndarray:
    return ButterworthFilter(order, cutoff).denominator()


def _actuator_faults(scenario: "Scenario", plant: Plant) -> list[ActuatorFault]:
    def program(value):
        return _cached_program(value, plant.state_names, plant.input_names)

    faults = []
    for cfg in scenario.faults:
        target = ALL_TARGETS if cfg.target == "all" else plant.input_names.index(cfg.target)
        end = np.inf if cfg.end is None else cfg.end
        rho = ubar = None
        stuck = False
        if cfg.kind in ("bias", "lock_in_place"):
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
    # one [fuzzy] layout for every subsystem: the same rule count, theta a (q, N) matrix
    return (src, n_inputs, n_sets, c_arr, s_arr), int(np.prod(n_sets[0]))


def compile_scenario(scenario: "Scenario") -> CompiledScenario:
    """Build the kernel's arguments for ``scenario`` (deterministic given its seed)."""
    plant = get_plant(scenario.plant.name)
    q, n = plant.q, plant.n_states
    steps = scenario.sim.steps
    params = plant.pack_params(scenario.plant.params)
    orders = np.asarray(plant.orders, np.int64)
    offsets = np.asarray(plant.offsets, np.int64)
    x0 = np.array([float(v) if not isinstance(v, str) else _cached_constant(v) for v in scenario.plant.x0])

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
        Q_key = tuple(map(tuple, Q)) if isinstance(Q, list) else float(Q)
        p_last[i, : orders[i]] = _cached_p_last(tuple(K), Q_key)  # P_i B_i from eq. (27)
    gains = np.tile([ctrl.gamma, ctrl.eta, ctrl.delta0, ROBUST_TERMS.index(ctrl.robust_term),
                     ctrl.boundary_width], (q, 1)).astype(np.float64)

    fuzzy, n_rules = _fuzzy_layout(scenario, plant)
    # one basis serves every subsystem when all have the same inputs and sets (no u_fi input)
    shared_basis = scenario.fuzzy.inputs == "state"
    filter_den = _cached_filter_denominator(scenario.filter.order, scenario.filter.cutoff)
    nf = scenario.filter.order

    table = ProgramTable()
    actuator = pack_actuator_faults(_actuator_faults(scenario, plant), table)
    actuator_args = (actuator["target"], actuator["start"], actuator["end"], actuator["rho"],
                     actuator["ubar"], actuator["stuck"])
    sensor_list = _sensor_faults(scenario, plant)
    sensor = pack_sensor_faults(sensor_list)

    # independent streams, so that switching one noise source on does not shift the others;
    # a source that is constant is passed as one row, which the loop broadcasts
    streams = [np.random.default_rng(s) for s in np.random.SeedSequence(scenario.seed).spawn(3)]
    dist_cfg = scenario.disturbance
    if dist_cfg.kind == "gaussian":
        disturbance = gaussian_samples(streams[0], steps + 1, _per_item(dist_cfg.mean, q),
                                       _per_item(dist_cfg.variance, q), dist_cfg.clip or np.inf)
    else:
        disturbance = np.zeros((1, q))
    noise_cfg = scenario.measurement_noise
    measurement_noise = gaussian_samples(streams[1], steps + 1, _per_item(noise_cfg.mean, n),
                                         _per_item(noise_cfg.variance, n), noise_cfg.clip or np.inf)
    unit_noise = (streams[2].standard_normal((steps + 1, len(sensor_list)))
                  if any(f.kind == "noise" for f in sensor_list) else np.zeros((1, len(sensor_list))))
    sensor_args = (sensor["target"], sensor["kind"], sensor["start"], sensor["end"], sensor["value"], unit_noise)

    Z0 = np.concatenate([x0, np.zeros(q * nf), np.full(q, ctrl.eps_hat0), np.full(q, ctrl.sigma0)])
    Theta0 = np.full((q, n_rules), ctrl.theta0)
    sim = (float(scenario.sim.dt), int(steps), MODES.index(scenario.sim.mode), int(scenario.sim.substeps),
           float(scenario.sim.divergence_bound))
    args = (plant.compiled_dynamics, params, orders, offsets, reference, p_last, gains, fuzzy, shared_basis,
            filter_den, actuator_args, table.arrays(), sensor_args, disturbance, measurement_noise, Z0,
            Theta0, sim)
    fault_time = scenario.metrics.fault_time
    metric_settings = np.empty(3)
    metric_settings[FAULT_TIME] = np.nan if fault_time is None else fault_time
    metric_settings[BAND] = scenario.metrics.band
    metric_settings[LAST_QUARTER_START] = 0.75 * scenario.sim.T
    return CompiledScenario(scenario, plant, args, reference, disturbance, steps, metric_settings)


def allocate_logs(rows: int, n: int, q: int) -> tuple:
    """Preallocated log arrays in the kernel's order (see ``LOG_FIELDS``)."""
    widths = {"x": n, "z": n}
    return tuple(np.full((rows, widths.get(name, q)), np.nan) for name in LOG_FIELDS)


Keep = Literal["full", "decimated", "metrics"]


def run_compiled(compiled: CompiledScenario, log_every: int = 1):
    """Run a compiled scenario; ``log_every = 0`` keeps metrics only (a :class:`RunSummary`)."""
    plant = compiled.plant
    rows = compiled.steps // log_every + 1 if log_every else 0
    logs = allocate_logs(rows, plant.n_states, plant.q)
    outputs, inputs = new_accumulators(plant.q)
    n_valid = int(closed_loop(*compiled.args, logs, log_every, compiled.metric_settings, outputs, inputs))
    if log_every:
        return SimulationResult.from_logs(compiled, logs, n_valid, log_every, outputs, inputs)
    return RunSummary.from_accumulators(compiled, n_valid, outputs, inputs)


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
    return run_compiled(compile_scenario(scenario), 1)


def simulate_batch(scenarios: Sequence["Scenario"], keep: Keep = "full", decimate: int = 10,
                   workers: int | None = None, progress: bool | Callable[[int], None] = False) -> list:
    """Run many scenarios in parallel on a pool of threads.

    Parameters
    ----------
    scenarios : sequence of Scenario
        Validated scenarios. They may share a structure (plant, fuzzy layout, filter order,
        fault kinds) and differ in values, or not: every entry runs the same compiled kernel.
    keep : {"full", "decimated", "metrics"}
        ``"full"``: a :class:`SimulationResult` with every sample; ``"decimated"``: every
        ``decimate``-th sample (metrics still use every sample); ``"metrics"``: a
        :class:`RunSummary` with the metrics only, accumulated during the run, so that memory
        does not grow with the horizon.
    decimate : int
        Decimation factor for ``keep = "decimated"`` (>= 1).
    workers : int, optional
        Threads; default: the number of CPUs.
    progress : bool or callable
        ``True`` shows a progress bar (Rich); a callable is called with 1 after each finished run
        (to drive a bar of the caller's).

    Returns
    -------
    list
        One result per scenario, in order. Entry ``i`` is bit-identical to
        ``simulate(scenarios[i])`` (decimated: at the samples kept; metrics: the same metrics).
    """
    if keep not in ("full", "decimated", "metrics"):
        raise ValueError(f"keep = {keep!r}: allowed: 'full', 'decimated', 'metrics'")
    if keep == "decimated" and (isinstance(decimate, bool) or not isinstance(decimate, int) or decimate < 1):
        raise ValueError(f"decimate = {decimate!r}: must be an integer >= 1")
    log_every = {"full": 1, "decimated": decimate, "metrics": 0}[keep]
    scenarios = list(scenarios)
    workers = max(1, min(workers or os.cpu_count() or 1, len(scenarios) or 1))

    def one(scenario):
        return run_compiled(compile_scenario(scenario), log_every)

    bar = None
    advance = progress if callable(progress) else None
    if progress is True:
        from rich.progress import Progress

        bar = Progress(transient=True)
        task = bar.add_task(f"{len(scenarios)} runs on {workers} threads", total=len(scenarios))
        bar.start()
        advance = lambda n: bar.advance(task, n)  # noqa: E731
    try:
        with ThreadPoolExecutor(max_workers=workers) as pool:
            results = []
            for result in pool.map(one, scenarios):
                results.append(result)
                if advance is not None:
                    advance(1)
    finally:
        if bar is not None:
            bar.stop()
    return results

"""The public entries: validate (already done by the scenario), seed, allocate, run the kernel.

:func:`compile_scenario` turns a resolved :class:`~fuzzyftc.scenarios.Scenario` into the named
structures of :func:`~fuzzyftc.simulation.kernel.closed_loop`, drawing every random number up
front from the scenario's seed; :func:`simulate` runs the compiled loop once and wraps its logs in
a :class:`~fuzzyftc.simulation.result.SimulationResult`. :func:`simulate_batch` does the same for
many scenarios on a pool of threads (the kernel releases the GIL), keeping full trajectories,
decimated ones, or metrics only.
"""

from __future__ import annotations

import functools
import os
import re
import signal
import threading
from collections.abc import Callable, Iterable, Sequence
from concurrent.futures import ThreadPoolExecutor
from concurrent.futures import TimeoutError as FutureTimeout
from dataclasses import dataclass
from pathlib import Path
from typing import TYPE_CHECKING, Any, Literal

import numpy as np
from numba.core.errors import NumbaError

from ..controllers import Controller, get_controller
from ..controllers.base import is_builtin
from ..faults.actuator import ALL_TARGETS, ActuatorFault, pack_actuator_faults
from ..faults.compiled import EXPRESSION_MODES, ExpressionMode, evaluator_for
from ..faults.disturbance import gaussian_samples
from ..faults.expressions import ProgramTable, compile_expression
from ..faults.sensor import SensorFault, pack_sensor_faults
from ..filters.butterworth import ButterworthFilter
from ..metrics import new_metric_state
from ..plants import Plant, PlantArrays, get_plant
from ..references import pack_references
from .kernel import kernel_for
from .lanes import LANES, LanesControl, lanes_key, run_lanes
from .plant_errors import describe, plant_exceptions
from .result import RunSummary, SimulationResult
from .structures import (
    CANCEL,
    CANCELLED,
    COMPLETED,
    DIVERGED,
    ERROR_OUTPUT,
    ERROR_STAGE,
    ERROR_TIME,
    MODES,
    OUTCOME,
    PLANT_ERROR,
    PROGRESS,
    STATUS_SIZE,
    Logs,
    LoopInputs,
    SimSettings,
)

if TYPE_CHECKING:  # pragma: no cover
    from ..scenarios.model import Scenario


@dataclass
class CompiledScenario:
    """Everything the kernel takes for one scenario, plus what the result needs to be read.

    The controller's data holds its mutable states; :func:`run_compiled` packs it afresh for every
    run after the first, so a compiled scenario can be run any number of times.
    """

    scenario: Scenario
    plant: Plant
    controller: Controller
    plant_arrays: PlantArrays
    controller_data: Any
    loop: LoopInputs
    Z0: np.ndarray
    state_blocks: tuple  # the controller's StateBlocks, in Z order
    steps: int
    runs: int = 0  # how often it has run: the first run may use the controller's data as packed

    @property
    def plant_data(self):
        """The plant as the loop's controllers see it (its function and arrays)."""
        from ..plants import PlantData

        return PlantData(self.plant.compiled_dynamics, *self.plant_arrays)

    @property
    def reference(self) -> np.ndarray:
        return self.loop.reference

    @property
    def disturbance(self) -> np.ndarray:
        return self.loop.disturbance


@functools.lru_cache(maxsize=4096)
def _cached_program(source, state_names: tuple, input_names: tuple):
    # pure in its arguments; batches compile the same few expressions thousands of times
    names = {
        "t": 0,
        **{s: 1 + j for j, s in enumerate(state_names)},
        **{u: 1 + len(state_names) + i for i, u in enumerate(input_names)},
    }
    indexed = {"x": (1, len(state_names)), "u": (1 + len(state_names), len(input_names))}
    return compile_expression(source, names, indexed)


@functools.lru_cache(maxsize=64)
def _cached_filter_denominator(order: int, cutoff: float) -> np.ndarray:
    return ButterworthFilter(order, cutoff).denominator()


def _actuator_faults(scenario: Scenario, plant: Plant) -> list[ActuatorFault]:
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


def _sensor_faults(scenario: Scenario, plant: Plant) -> list[SensorFault]:
    faults: list[SensorFault] = []
    for cfg in scenario.sensor_faults:
        targets = range(plant.n_states) if cfg.target == "all" else [plant.state_names.index(cfg.target)]
        end = np.inf if cfg.end is None else cfg.end
        faults.extend(SensorFault(cfg.kind, j, cfg.start, end, cfg.value) for j in targets)
    return faults


def _per_item(value, count) -> list:
    return list(value) if isinstance(value, list) else [value] * count


def compile_scenario(scenario: Scenario) -> CompiledScenario:
    """Build the kernel's arguments for ``scenario`` (deterministic given its seed)."""
    plant = get_plant(scenario.plant.name)
    q, n = plant.q, plant.n_states
    steps = scenario.sim.steps
    controller = get_controller(scenario.controller.kind)
    config = scenario.controller
    nf = scenario.filter.order

    table = ProgramTable()
    actuator = pack_actuator_faults(_actuator_faults(scenario, plant), table)
    sensor_list = _sensor_faults(scenario, plant)

    # independent streams, so that switching one noise source on does not shift the others;
    # a source that is constant is passed as one row, which the loop broadcasts
    streams = [np.random.default_rng(s) for s in np.random.SeedSequence(scenario.seed).spawn(3)]
    dist_cfg = scenario.disturbance
    if dist_cfg.kind == "gaussian":
        disturbance = gaussian_samples(
            streams[0], steps + 1, _per_item(dist_cfg.mean, q), _per_item(dist_cfg.variance, q), dist_cfg.clip or np.inf
        )
    else:
        disturbance = np.zeros((1, q))
    noise_cfg = scenario.measurement_noise
    measurement_noise = gaussian_samples(
        streams[1], steps + 1, _per_item(noise_cfg.mean, n), _per_item(noise_cfg.variance, n), noise_cfg.clip or np.inf
    )
    unit_noise = (
        streams[2].standard_normal((steps + 1, len(sensor_list)))
        if any(f.kind == "noise" for f in sensor_list)
        else np.zeros((1, len(sensor_list)))
    )

    sim = SimSettings(
        dt=float(scenario.sim.dt),
        steps=int(steps),
        mode=MODES.index(scenario.sim.mode),
        substeps=int(scenario.sim.substeps),
        bound=float(scenario.sim.divergence_bound),
        log_every=0,
    )
    loop = LoopInputs(
        reference=pack_references(scenario.reference, q),
        filter_den=_cached_filter_denominator(nf, scenario.filter.cutoff),
        limit=scenario.actuator_limits(q),
        actuator=actuator,
        programs=table.arrays(),
        sensor=pack_sensor_faults(sensor_list, unit_noise),
        disturbance=disturbance,
        measurement_noise=measurement_noise,
        sim=sim,
    )
    Z0 = np.concatenate(
        [scenario.initial_state(), np.zeros(q * nf), controller.initial_states(config, scenario, plant)]
    )
    return CompiledScenario(
        scenario=scenario,
        plant=plant,
        controller=controller,
        plant_arrays=plant.pack(scenario.plant.params),
        controller_data=controller.pack(config, scenario, plant),
        loop=loop,
        Z0=Z0,
        state_blocks=tuple(controller.states(config, plant)),
        steps=steps,
    )


OUTCOMES = {COMPLETED: "completed", DIVERGED: "diverged", CANCELLED: "cancelled", PLANT_ERROR: "plant_error"}


class RunControl:
    """Watch and stop one run from another thread while the compiled loop runs.

    The loop writes its progress into a small shared array every few dozen samples and stops at
    the next look after :meth:`cancel`; a cancelled run returns the samples it computed, with
    ``result.outcome == "cancelled"``.

    Examples
    --------
    >>> control = RunControl()
    >>> threading.Thread(target=lambda: simulate(scenario, control=control)).start()  # doctest: +SKIP
    >>> control.progress, control.cancel()  # doctest: +SKIP
    """

    def __init__(self):
        self.status = np.zeros(STATUS_SIZE)
        self.steps: int | None = None

    def cancel(self) -> None:
        """Ask the loop to stop at its next look (within ``STATUS_EVERY`` samples)."""
        self.status[CANCEL] = 1.0

    @property
    def cancelled(self) -> bool:
        """Whether :meth:`cancel` was called."""
        return bool(self.status[CANCEL])

    @property
    def progress(self) -> float:
        """Fraction of the samples computed, in ``[0, 1]``."""
        return 0.0 if not self.steps else min(1.0, float(self.status[PROGRESS]) / (self.steps + 1))


@functools.lru_cache(maxsize=64)
def _no_logs(n: int, q: int, n_signals: int) -> Logs:
    # metrics-only runs log nothing: the same empty arrays serve every run (never written)
    return Logs(
        x=np.empty((0, n)),
        z=np.empty((0, n)),
        u=np.empty((0, q)),
        ua=np.empty((0, q)),
        uf=np.empty((0, q)),
        controller=np.empty((0, n_signals, q)),
    )


def allocate_logs(rows: int, n: int, q: int, n_signals: int) -> Logs:
    """Preallocated log arrays (NaN until written)."""
    if rows == 0:
        return _no_logs(n, q, n_signals)
    return Logs(
        x=np.full((rows, n), np.nan),
        z=np.full((rows, n), np.nan),
        u=np.full((rows, q), np.nan),
        ua=np.full((rows, q), np.nan),
        uf=np.full((rows, q), np.nan),
        controller=np.full((rows, n_signals, q), np.nan),
    )


Keep = Literal["full", "decimated", "metrics"]


def run_compiled(
    compiled: CompiledScenario,
    log_every: int = 1,
    control: RunControl | None = None,
    expressions: ExpressionMode = "auto",
):
    """Run a compiled scenario; ``log_every = 0`` keeps metrics only (a :class:`RunSummary`);
    ``expressions``: how the fault expressions are evaluated (:func:`check_expressions`)."""
    plant, controller = compiled.plant, compiled.controller
    rows = compiled.steps // log_every + 1 if log_every else 0
    logs = allocate_logs(rows, plant.n_states, plant.q, len(controller.signals))
    scenario = compiled.scenario
    metrics = new_metric_state(scenario, plant.q, sum(b.size for b in compiled.state_blocks))
    outputs, inputs, final_states = metrics.outputs, metrics.inputs, metrics.final_states
    evaluate, compiled_expressions = evaluator_for(compiled.loop.programs, expressions)
    loop = compiled.loop._replace(
        sim=compiled.loop.sim._replace(log_every=int(log_every), compiled_expressions=compiled_expressions)
    )
    control = control or RunControl()
    control.steps = compiled.steps
    status = control.status
    kernel = kernel_for(type(controller), is_builtin(controller))  # type: ignore[arg-type]  # a class is hashable
    # the controller's data holds its states: a rerun of the same compiled scenario packs it afresh
    if compiled.runs:
        compiled.controller_data = controller.pack(scenario.controller, scenario, plant)
    compiled.runs += 1
    data = compiled.controller_data
    try:
        with plant_exceptions() as raised:  # what the plant's function raised: named in the failure, not printed
            arrays = compiled.plant_arrays
            n_valid = int(
                kernel(plant.compiled_dynamics, evaluate, arrays, data, loop, compiled.Z0, logs, metrics, status)
            )
    except NumbaError as exc:
        if is_builtin(controller):
            raise
        from ..scenarios import ScenarioError

        raise ScenarioError(compile_failure(controller, exc)) from None
    if log_every:
        finals = _final_states(compiled, final_states)
        outcome = OUTCOMES[int(status[OUTCOME])]
        failure = _plant_error(compiled, status, describe(raised)) if outcome == "plant_error" else None
        return SimulationResult.from_logs(compiled, logs, n_valid, log_every, outputs, inputs, finals, outcome, failure)
    return summarise(compiled, n_valid, outputs, inputs, final_states, status, describe(raised))


def compile_failure(controller: Controller, exc: Exception) -> str:
    """One line for a user's controller that Numba cannot compile: the first line of Numba's
    message that says what (its colours removed) and the first place it names outside fuzzyftc."""
    text = re.sub(r"\x1b\[[0-9;]*m", "", str(exc))
    lines = [line.strip() for line in text.splitlines()]
    reason = next((line for line in lines if line and not line.startswith("Failed in")), type(exc).__name__)
    package = Path(__file__).resolve().parents[1]
    places = [
        (Path(file), line)
        for file, line in re.findall(r'File "([^"]+)", line (\d+)', text)
        if not Path(file).resolve().is_relative_to(package)
    ]
    where = f" ({places[0][0].name}, line {places[0][1]})" if places else ""
    return f"controller {controller.kind!r}: Numba cannot compile its law: {reason}{where}"


def summarise(
    compiled: CompiledScenario, n_valid: int, outputs, inputs, final_states, status, raised: str | None = None
) -> RunSummary:
    """The :class:`RunSummary` of a metrics-only run from what the loop left: its samples, metric
    accumulators, the controller's states at the last good sample and the status array
    (``raised``: what the plant's function raised, if the run failed by it)."""
    outcome = OUTCOMES[int(status[OUTCOME])]
    failure = _plant_error(compiled, status, raised) if outcome == "plant_error" else None
    return RunSummary.from_accumulators(
        compiled, n_valid, outputs, inputs, _final_states(compiled, final_states), outcome, failure
    )


def _plant_error(compiled: CompiledScenario, status: np.ndarray, raised: str | None) -> str:
    plant = compiled.plant
    output = plant.state_names[plant.offsets[int(status[ERROR_OUTPUT])] + plant.orders[int(status[ERROR_OUTPUT])] - 1]
    unwritten = f"out[{int(status[ERROR_OUTPUT])}] (the rate of {output})"
    cause = (
        f"it raised {raised}, leaving {unwritten} unwritten"
        if raised
        else f"it left {unwritten} unwritten (it must write every output at every call)"
    )
    return (
        f"plant {plant.name!r}: its dynamics function failed at t = {status[ERROR_TIME]:.10g} s "
        f"(RK4 stage {int(status[ERROR_STAGE])}): {cause}"
    )


def _final_states(compiled: CompiledScenario, values: np.ndarray) -> dict[str, np.ndarray]:
    """The controller's ``final_metrics`` states at the last good sample, by name."""
    out, offset = {}, 0
    for block in compiled.state_blocks:
        if block.name in compiled.controller.final_metrics:
            out[block.name] = values[offset : offset + block.size].copy()
        offset += block.size
    return out


def _check_scenario(scenario, where: str) -> None:
    from ..scenarios import Scenario, ScenarioError

    if not isinstance(scenario, Scenario):
        raise ScenarioError(
            f"{where}: expected a Scenario from fuzzyftc.load_scenario, got {type(scenario).__name__} {scenario!r:.60}"
        )


def estimated_bytes(scenario: Scenario, log_every: int) -> dict[str, int]:
    """What one run of ``scenario`` will allocate, by part, before anything is allocated.

    ``log_every`` as in :func:`run_compiled` (0: metrics only). The noise arrays are drawn up front
    (one row per sample), the logs hold one row per logged sample, the fuzzy controllers hold
    ``theta`` and the four stage bases.
    """
    plant = get_plant(scenario.plant.name)
    controller = get_controller(scenario.controller.kind)
    n, q = plant.n_states, plant.q
    samples = scenario.sim.steps + 1
    rows = (samples - 1) // log_every + 1 if log_every else 0
    parts = {"trajectory logs": rows * (2 * n + 3 * q + len(controller.signals) * q) * 8}
    if scenario.disturbance.kind == "gaussian" and np.any(np.asarray(scenario.disturbance.variance) > 0):
        parts["disturbance draws"] = samples * q * 8
    if np.any(np.asarray(scenario.measurement_noise.variance) > 0):
        parts["measurement noise draws"] = samples * n * 8
    noisy = sum(len(_sensor_faults_of(f, plant)) for f in scenario.sensor_faults if f.kind == "noise")
    if noisy:
        parts["sensor noise draws"] = samples * noisy * 8
    if controller.uses_fuzzy:
        bases = 1 if scenario.fuzzy.inputs == "state" else q
        parts["fuzzy rules"] = (q + 4 * bases + 2) * scenario.fuzzy.rules * 8
    return parts


#: One evaluation of the plant's function, with the faults, the filter and the RK4 arithmetic
#: around it, in evaluations of one fuzzy rule of one subsystem (measured: about 0.4 us against
#: 0.7 ns on the project's machine, docs/explorer.md)
PLANT_EVALUATION_COST = 512


def estimated_cost(scenario: Scenario) -> int:
    """The work of one run of ``scenario``, in evaluations of one fuzzy rule, before it starts.

    ``steps x (control-law evaluations x rules + plant evaluations x PLANT_EVALUATION_COST)``
    per step: in continuous mode the control law and the plant are evaluated at each of the four
    RK4 stages; in sampled mode the control law once per step and the plant at the four stages
    of each of ``sim.substeps``. ``rules``: the fuzzy rules of every subsystem of a fuzzy
    controller (``q x fuzzy.rules``), 0 for the others. On the project's machine one unit is
    0.3 to 0.7 ns (``paper-case3``: 1.4e7 units, 10 ms).
    """
    plant = get_plant(scenario.plant.name)
    rules = plant.q * scenario.fuzzy.rules if get_controller(scenario.controller.kind).uses_fuzzy else 0
    sim = scenario.sim
    continuous = sim.mode == "continuous"
    law_evaluations = 4 if continuous else 1
    plant_evaluations = 4 if continuous else 4 * sim.substeps
    return sim.steps * (law_evaluations * rules + plant_evaluations * PLANT_EVALUATION_COST)


def _sensor_faults_of(cfg, plant) -> range | list:
    return range(plant.n_states) if cfg.target == "all" else [cfg.target]


def check_memory(scenario: Scenario, log_every: int, runs: int = 1) -> int:
    """Refuse (:class:`~fuzzyftc.ScenarioError`) a run, or ``runs`` runs kept together, that would
    allocate more than :func:`fuzzyftc.limits.memory_limit`; returns the estimate in bytes."""
    from ..limits import memory_limit
    from ..scenarios import ScenarioError

    parts = estimated_bytes(scenario, log_every)
    kept = parts.get("trajectory logs", 0) * runs
    total = sum(parts.values()) - parts.get("trajectory logs", 0) + kept
    try:
        limit = memory_limit()
    except ValueError as exc:
        raise ScenarioError(str(exc)) from None
    if total > limit:
        gib = 1024**3
        detail = ", ".join(f"{name} {size / gib:.3g} GiB" for name, size in parts.items() if size)
        way_out = (
            'keep metrics only (simulate_batch(..., keep="metrics"), or `fuzzyftc run --no-trajectory`), '
            if kept
            else ""
        )
        raise ScenarioError(
            f"{scenario.name}: sim.T / sim.dt = {scenario.sim.steps + 1:,} samples"
            + (f" x {runs:,} runs" if runs > 1 else "")
            + f" would allocate about {total / gib:.3g} GiB ({detail}), above the limit of {limit / gib:.3g} GiB "
            f"(FUZZYFTC_MEMORY_LIMIT); {way_out}shorten sim.T or lengthen sim.dt"
        )
    return total


def _block_interrupts_in_this_thread() -> None:
    """Let Ctrl-C go to the main thread: a worker thread inside the compiled loop cannot act on it,
    and a signal that lands there would leave the main thread waiting for the run's end."""
    if threading.current_thread() is not threading.main_thread() and hasattr(signal, "pthread_sigmask"):
        signal.pthread_sigmask(signal.SIG_BLOCK, {signal.SIGINT})


def _result_interruptibly(future):
    """``future.result()``, waking every 50 ms so that Ctrl-C is seen promptly."""
    while True:
        try:
            return future.result(timeout=0.05)
        except FutureTimeout:
            continue


def _wait_interruptibly(thread: threading.Thread, controls) -> None:
    """Join ``thread`` from the main thread so that Ctrl-C still arrives: on KeyboardInterrupt the
    runs are cancelled (the loop stops within ``STATUS_EVERY`` samples) and it is raised again."""
    try:
        while thread.is_alive():
            thread.join(0.05)
    except KeyboardInterrupt:
        for control in controls:
            control.cancel()
        thread.join()
        raise


def check_expressions(expressions) -> None:
    """Refuse an ``expressions`` option that is not one of ``EXPRESSION_MODES``."""
    from ..scenarios import ScenarioError

    if not (isinstance(expressions, str) and expressions in EXPRESSION_MODES):
        raise ScenarioError(f"expressions = {expressions!r}: allowed: {', '.join(map(repr, EXPRESSION_MODES))}")


def simulate(
    scenario: Scenario, control: RunControl | None = None, expressions: ExpressionMode = "auto"
) -> SimulationResult:
    """Run one closed-loop simulation of ``scenario``.

    Parameters
    ----------
    scenario : Scenario
        From :func:`fuzzyftc.load_scenario` (validated and resolved).
    control : RunControl, optional
        To watch the run's progress or cancel it from another thread.
    expressions : {"auto", "compiled", "interpreted"}
        How the loop evaluates the fault expressions (:mod:`fuzzyftc.faults.compiled`): by the
        interpreter, compiled to machine code for their structure, or ``"auto"``: compiled if
        this process or an earlier one compiled the structure (loaded from the disk cache),
        interpreted otherwise; a single run never waits for the compiler (a batch does, see
        :func:`simulate_batch`). The results are the same bits.

    Returns
    -------
    SimulationResult
        Logs at every sample ``t_k = k dt``. If the run diverged it holds the samples up to the
        last finite one, and ``diverged_at`` says when (``result.metrics()`` marks it too).

    Raises
    ------
    ScenarioError
        If ``scenario`` is not a validated Scenario, or the run would allocate more memory than
        allowed (:func:`check_memory`).
    KeyboardInterrupt
        Ctrl-C stops the compiled loop within a fraction of a second.
    """
    _check_scenario(scenario, "simulate")
    check_expressions(expressions)
    check_memory(scenario, 1)
    control = control or RunControl()
    compiled = compile_scenario(scenario)
    if expressions == "auto":
        expressions = "available"  # type: ignore[assignment]  # one run: never wait for the compiler
    if threading.current_thread() is not threading.main_thread():
        return run_compiled(compiled, 1, control, expressions)
    results: list = []
    failures: list = []

    def work():
        _block_interrupts_in_this_thread()
        try:
            results.append(run_compiled(compiled, 1, control, expressions))
        except BaseException as exc:  # raised again in the caller's thread, as if run there
            failures.append(exc)

    thread = threading.Thread(target=work, daemon=True)
    thread.start()
    _wait_interruptibly(thread, [control])
    if failures:
        raise failures[0]
    return results[0]


def simulate_batch(
    scenarios: Sequence[Scenario],
    keep: Keep = "full",
    decimate: int = 10,
    workers: int | None = None,
    progress: bool | Callable[[int], None] = False,
    lanes: bool = False,
    expressions: ExpressionMode = "auto",
) -> list:
    """Run many scenarios in parallel on a pool of threads.

    Parameters
    ----------
    scenarios : sequence of Scenario
        Validated scenarios. They may share a structure (plant, controller, fuzzy layout, filter
        order, fault kinds) and differ in values, or not: every entry runs the compiled kernel of
        its controller kind.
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
    lanes : bool
        With ``keep = "metrics"``, advance up to :data:`~fuzzyftc.fuzzy.lanes.LANES` runs of the
        same structure together, their fuzzy arithmetic with the run as the innermost axis
        (:mod:`fuzzyftc.simulation.lanes`: DAFFTTC with a shared basis in continuous mode; other
        runs go one by one). Off by default: on this project's machine it is about half as fast
        as one run per call (docs/performance.md says why); the results are the same bits.
    expressions : {"auto", "compiled", "interpreted"}
        How the fault expressions are evaluated, as in :func:`simulate`; with ``"auto"`` a batch
        compiles a structure of expressions (any numbers) once the process has run it
        ``AUTO_AFTER`` (16) times.

    Returns
    -------
    list
        One result per scenario, in order. Entry ``i`` is bit-identical to
        ``simulate(scenarios[i])`` (decimated: at the samples kept; metrics: the same metrics).
    """
    from ..scenarios import ScenarioError

    if keep not in ("full", "decimated", "metrics"):
        raise ScenarioError(f"keep = {keep!r}: allowed: 'full', 'decimated', 'metrics'")
    if keep == "decimated" and (isinstance(decimate, bool) or not isinstance(decimate, int) or decimate < 1):
        raise ScenarioError(f"decimate = {decimate!r}: must be an integer >= 1")
    if workers is not None and (isinstance(workers, bool) or not isinstance(workers, int) or workers < 1):
        raise ScenarioError(f"workers = {workers!r}: must be an integer >= 1, or None for one per CPU")
    if not (progress is None or isinstance(progress, bool) or callable(progress)):
        raise ScenarioError(f"progress = {progress!r}: must be True, False or a callable")
    if not isinstance(lanes, bool):
        raise ScenarioError(f"lanes = {lanes!r}: must be True or False")
    check_expressions(expressions)
    if isinstance(scenarios, (str, bytes)) or not isinstance(scenarios, Iterable):
        raise ScenarioError(f"scenarios: expected a sequence of Scenario, got {type(scenarios).__name__}")
    log_every = {"full": 1, "decimated": decimate, "metrics": 0}[keep]
    scenarios = list(scenarios)
    for i, scenario in enumerate(scenarios):
        _check_scenario(scenario, f"simulate_batch: scenarios[{i}]")
    # every kept trajectory is held at once; other arrays only while a run runs
    if scenarios:
        largest = max(scenarios, key=lambda sc: sc.sim.steps)
        check_memory(largest, log_every, len(scenarios) if log_every else 1)
    workers = max(1, min(workers or os.cpu_count() or 1, len(scenarios) or 1))
    controls: set[RunControl] = set()
    stop = threading.Event()

    def one(compiled):
        control = RunControl()
        controls.add(control)
        try:
            return run_compiled(compiled, log_every, control, expressions)
        finally:
            controls.discard(control)

    def together(group):
        control = LanesControl()
        controls.add(control)
        try:
            with plant_exceptions() as raised:
                rows = run_lanes(group, control, expressions)
        finally:
            controls.discard(control)
        failed = [row for row in rows if OUTCOMES[int(row[-1][OUTCOME])] == "plant_error"]
        cause = describe(raised) if len(failed) == 1 else None  # which run raised what is known for one only
        return [summarise(compiled, *row, raised=cause) for compiled, row in zip(group, rows)]

    def chunk(indices):
        """The runs ``indices``: those that share a lanes key together, the others one by one."""
        _block_interrupts_in_this_thread()
        if stop.is_set():
            return [None] * len(indices)
        compiled = [compile_scenario(scenarios[i]) for i in indices]
        groups: dict = {}
        for position, c in enumerate(compiled):
            groups.setdefault(lanes_key(c, log_every) if len(indices) > 1 else None, []).append(position)
        out = [None] * len(indices)
        for key, members in groups.items():
            if key is None or len(members) < 2:
                for position in members:
                    out[position] = one(compiled[position])
            else:
                for position, result in zip(members, together([compiled[p] for p in members])):
                    out[position] = result
        return out

    bar = None
    advance = progress if callable(progress) else None
    if progress is True:
        from rich.progress import Progress

        bar = Progress(transient=True)
        task = bar.add_task(f"{len(scenarios)} runs on {workers} threads", total=len(scenarios))
        bar.start()
        advance = lambda n: bar.advance(task, n)
    pool = ThreadPoolExecutor(max_workers=workers)
    try:
        size = LANES if lanes and log_every == 0 else 1
        chunks = [range(start, min(start + size, len(scenarios))) for start in range(0, len(scenarios), size)]
        results = []
        for future in [pool.submit(chunk, indices) for indices in chunks]:
            done = _result_interruptibly(future)
            results.extend(done)
            if advance is not None:
                advance(len(done))
    except KeyboardInterrupt:
        stop.set()  # Ctrl-C: the running loops stop within STATUS_EVERY samples, the rest never start
        for control in list(controls):
            control.cancel()
        pool.shutdown(wait=True, cancel_futures=True)
        raise
    finally:
        pool.shutdown(wait=True)
        if bar is not None:
            bar.stop()
    return results

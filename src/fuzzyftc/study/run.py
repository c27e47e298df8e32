"""Running a study: tune every controller on the training runs with the same budget, once per tuning
seed, then evaluate every tuned controller on the held-out test runs, all on one Dask cluster.

The tuning of each controller is a :class:`fuzzyftc.tuning.TuningProblem`, solved once per sampler
seed (its Optuna study, named ``<study>-<controller>-seed-<seed>``, in one database); the number
of trials is ``budget // training runs`` for every controller and seed, so each receives exactly
``trials * training runs`` simulated runs per seed. From every search two candidates go to the
test set: the best trial that meets the constraints (*constrained*) and the best ignoring them
(*unconstrained*, from the same trials); and, for the test set's Pareto front, up to
``pareto_points`` trials of each controller's feasible training front (*front*).

The test runs are built from the base and the test sets (the world: plant, faults, noise,
simulation; a controller entry cannot change it, :data:`~fuzzyftc.study.spec.CONTROLLER_KEYS`),
and each is compared with the training runs twice: a test run whose world equals a training
run's is refused (the effective runs compared, seeds included); and each test set is labelled
*interpolation* when its faults (kind and actuator), plant, mode and measurement are those of the
training family (only magnitudes, onsets and seeds differ) or *extrapolation* otherwise, with the
reasons (:func:`held_out_label`). A controller with a model of the plant (a ``model_params``
key, computed torque) keeps the nominal model on a test run whose plant differs.
"""

from __future__ import annotations

import copy
import time
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path
from typing import TYPE_CHECKING, Any

from ..scenarios.loader import ScenarioError, apply_overrides, validate_scenario
from ..tuning.files import expand_sets, read_base
from ..tuning.problem import TuningProblem
from ..tuning.spec import TuneOptions, TuningError, digest
from .result import StudyResult, pareto_axes
from .spec import CONTROLLER_KEYS, StudySection

if TYPE_CHECKING:  # pragma: no cover
    pass

#: the candidates each search hands to the test set
CHOICES = ("constrained", "unconstrained")
INTERPOLATION, EXTRAPOLATION = "interpolation", "extrapolation"


@dataclass
class TestRun:
    """One held-out run: its set, family, magnitude, seed, raw scenario (without a controller),
    and its set's label against the training family (``group``, ``reasons``)."""

    set: str
    family: str
    magnitude: float | None
    seed: int
    raw: dict
    group: str = INTERPOLATION
    reasons: tuple[str, ...] = ()


@dataclass
class StudyPlan:
    """What a study runs: one tuning problem per controller (solved once per tuning seed), the
    test runs, the trial count."""

    spec: StudySection
    base: dict
    problems: dict[str, TuningProblem]  # controller name -> its tuning problem (sampler seed: spec.seed)
    controller_sets: dict[str, dict]  # controller name -> its overrides
    test_runs: list[TestRun]
    trials: int
    nominal_plant: dict = field(default_factory=dict)  # the training plant's resolved parameters

    @property
    def train_runs(self) -> int:
        """Training runs per candidate (the same for every controller)."""
        return len(next(iter(self.problems.values())).runs)

    @property
    def seeds(self) -> list[int]:
        """The tuning (sampler) seeds."""
        return self.spec.sampler_seeds

    @property
    def chunk(self) -> int:
        """Runs per Dask task."""
        return self.spec.chunk

    def describe(self) -> str:
        """One line about what the study runs."""
        groups = {g: sum(1 for r in self.test_runs if r.group == g) for g in (INTERPOLATION, EXTRAPOLATION)}
        return (
            f"study {self.spec.name}: {len(self.problems)} controllers ({', '.join(self.problems)}), each tuned "
            f"with {len(self.seeds)} sampler seeds for {self.trials} trials x {self.train_runs} training runs = "
            f"{self.trials * self.train_runs} simulated runs per seed, then tested on {len(self.test_runs)} "
            f"held-out runs ({groups[INTERPOLATION]} interpolation, {groups[EXTRAPOLATION]} extrapolation)"
        )

    def problem_for(self, controller: str, seed: int) -> TuningProblem:
        """``controller``'s tuning problem with sampler seed ``seed`` (its own Optuna study)."""
        problem = copy.copy(self.problems[controller])
        problem.name = f"{self.spec.name}-{controller}-seed-{seed}"
        problem.options = problem.options.model_copy(update={"seed": seed})
        return problem

    def execute(self, storage: str, evaluator, **progress) -> StudyResult:
        """:func:`run_study` of this plan."""
        return run_study(self, storage, evaluator, **progress)

    def write(self, result: StudyResult, out: Path, wall_seconds: float) -> dict:
        """:func:`fuzzyftc.study.write_study` of a result of this plan."""
        from .report import write_study

        return write_study(result, out, wall_seconds)

    def closing(self, summary: dict) -> list[str]:
        """The lines the command prints at the end: the first tuning seed's ranking and the verdict."""
        primary = summary["primary"]
        first = summary["rankings"][0]
        lines = [
            f"ranking on {primary}, tuning seed {first['tuning_seed']} ({first['choice']}; score: the geometric "
            "mean over the test sets of the set mean over the lowest set mean):"
        ]
        lines += [
            f"{r['rank']}. {r['controller']}: {r['failed']} of {r['runs']} failed, score {r['score']:.3g} "
            f"[{r['score_low']:.3g}, {r['score_high']:.3g}], mean {primary} {r[primary]:.4g}"
            for r in first["table"]
        ]
        return lines + summary["verdict"]

    def test_raws(self, controller: str, params: dict) -> list[dict]:
        """The test runs with ``controller``'s overrides and tuned ``params`` applied; a controller
        with a model of the plant keeps the nominal (training) model where a test run's plant differs."""
        overrides = {**self.controller_sets[controller], **params}
        raws = []
        for run in self.test_runs:
            raw = apply_overrides(copy.deepcopy(run.raw), dict(overrides), f"test {run.set}")
            raws.append(self._nominal_model(raw, controller))
        return raws

    def _nominal_model(self, raw: dict, controller: str) -> dict:
        from ..controllers import get_controller

        scenario = validate_scenario(copy.deepcopy(raw), f"test {raw.get('name')}")
        if "model_params" not in get_controller(scenario.controller.kind).Config.model_fields:
            return raw
        differ = {k: v for k, v in self.nominal_plant.items() if scenario.plant.params.get(k) != v}
        if not differ:
            return raw
        own = dict(scenario.controller.model_params)  # a model error the entry asks for stays
        return apply_overrides(raw, {"controller.model_params": {**differ, **own}}, f"{controller}: nominal model")


def world(scenario) -> dict:
    """What a run simulates apart from the controller: the validated scenario without its name,
    description and the controller's keys (:data:`~fuzzyftc.study.spec.CONTROLLER_KEYS`)."""
    dumped = scenario.model_dump(mode="json")
    for key in ("name", "description", *CONTROLLER_KEYS):
        dumped.pop(key, None)
    return dumped


def scenario_identity(raw: dict, label: str) -> str:
    """The digest of a run's world (:func:`world`): two runs with the same identity put every
    controller in the same situation, seeds included."""
    try:
        scenario = validate_scenario(copy.deepcopy(raw), label)
    except ScenarioError as exc:
        raise TuningError(str(exc)) from None
    return digest(world(scenario))


def conditions(scenario) -> dict[str, Any]:
    """The content of a run that decides interpolation or extrapolation: which faults act on which
    actuators and sensors (not their magnitudes or onsets), the plant and its parameters, the
    discretisation, whether the measurement is noisy, the disturbance's kind."""
    from ..plants import get_plant

    plant = get_plant(scenario.plant.name)

    def targets(target, names):
        return list(names) if target == "all" else [target]

    noise = scenario.measurement_noise
    return {
        "faults": {(f.kind, t) for f in scenario.faults for t in targets(f.target, plant.input_names)},
        "sensor faults": {(f.kind, t) for f in scenario.sensor_faults for t in targets(f.target, plant.state_names)},
        "plant": scenario.plant.name,
        "plant parameters": dict(scenario.plant.params),
        "mode": (scenario.sim.mode, scenario.sim.dt, scenario.sim.substeps),
        "measurement noise": any(
            v > 0 for v in (noise.variance if isinstance(noise.variance, list) else [noise.variance])
        ),
        "disturbance": scenario.disturbance.kind,
    }


def held_out_label(test, training: list) -> tuple[str, tuple[str, ...]]:
    """``(group, reasons)`` of a test scenario against the training scenarios: *interpolation* when
    every fault (kind, actuator) and sensor fault of the test run occurs in the training family and
    its plant, parameters, mode, measurement and disturbance are those of a training run;
    *extrapolation* otherwise, ``reasons`` saying what is new."""
    seen = [conditions(s) for s in training]
    mine = conditions(test)
    reasons = []
    for key in ("faults", "sensor faults"):
        new = mine[key] - set().union(*(c[key] for c in seen))
        if new:
            listed = ", ".join(f"{kind} on {target}" for kind, target in sorted(new))
            reasons.append(f"{key} not in training: {listed}")
    first = seen[0]
    if mine["plant"] != first["plant"]:
        reasons.append(f"plant {mine['plant']} (training: {first['plant']})")
    else:
        changed = [
            f"{k} {first['plant parameters'].get(k)!r} -> {v!r}"
            for k, v in mine["plant parameters"].items()
            if all(c["plant parameters"].get(k) != v for c in seen)
        ]
        if changed:
            reasons.append("plant parameters: " + ", ".join(changed))
    if all(c["mode"] != mine["mode"] for c in seen):
        mode, dt, substeps = mine["mode"]
        reasons.append(f"sim.mode {mode} at dt = {dt:g} s (training: {first['mode'][0]} at {first['mode'][1]:g} s)")
    if mine["measurement noise"] and not any(c["measurement noise"] for c in seen):
        reasons.append("measurement noise (training: none)")
    if all(c["disturbance"] != mine["disturbance"] for c in seen):
        reasons.append(f"disturbance {mine['disturbance']} (training: {first['disturbance']})")
    return (EXTRAPOLATION if reasons else INTERPOLATION), tuple(reasons)


def plan_study(spec: StudySection, folder: Path, label: str, modules: tuple[str, ...] = ()) -> StudyPlan:
    """Expand a study file into its tuning problems and test runs, checking that no test run repeats
    a training run, labelling each test set, and that the budget buys at least one trial."""
    _, base = read_base(spec.base, folder, label)
    shared_set = copy.deepcopy(spec.set)
    if spec.settling_time is not None:
        shared_set["metrics.settling_time"] = spec.settling_time
    try:
        shared = apply_overrides(copy.deepcopy(base), shared_set, f"{label}: study.set")
        train = expand_sets(shared, spec.train, label)
        test = []
        for test_set in spec.test:
            for raw in expand_sets(shared, [test_set], label):
                test.append(TestRun(test_set.name, test_set.family, test_set.magnitude, raw["seed"], raw))
    except ScenarioError as exc:
        raise TuningError(str(exc)) from None
    if spec.budget < len(train):
        raise TuningError(
            f"{label}: study.budget = {spec.budget}: below the {len(train)} training runs one trial "
            "needs; give a budget of at least that"
        )
    training = [_validated(raw, f"{label}: train {raw['name']}") for raw in train]
    seen = {digest(world(s)): raw["name"] for s, raw in zip(training, train)}
    labels: dict[str, tuple[str, tuple[str, ...]]] = {}
    for run in test:
        scenario = _validated(run.raw, f"{label}: test {run.raw['name']}")
        key = digest(world(scenario))
        if key in seen:
            raise TuningError(
                f"{label}: test run {run.raw['name']!r} is the training run {seen[key]!r}; the test "
                "set must be held out (change its fault, onset, noise or seeds)"
            )
        if run.set not in labels:
            labels[run.set] = held_out_label(scenario, training)
        run.group, run.reasons = labels[run.set]
    options = TuneOptions.model_validate({k: getattr(spec, k) for k in TuneOptions.model_fields})
    problems, sets = {}, {}
    for entry in spec.controllers:
        runs = [
            apply_overrides(copy.deepcopy(raw), copy.deepcopy(entry.set), f"{label}: {entry.name}") for raw in train
        ]
        problem = TuningProblem(
            name=f"{spec.name}-{entry.name}",
            base=apply_overrides(copy.deepcopy(shared), copy.deepcopy(entry.set), entry.name),
            runs=runs,
            parameters=list(entry.parameters),
            options=options,
            modules=modules,
        )
        problem.check()
        problems[entry.name], sets[entry.name] = problem, dict(entry.set)
    nominal = dict(training[0].plant.params)
    return StudyPlan(spec, shared, problems, sets, test, spec.budget // len(train), nominal)


def _validated(raw: dict, label: str):
    try:
        return validate_scenario(copy.deepcopy(raw), label)
    except ScenarioError as exc:
        raise TuningError(str(exc)) from None


def front_candidates(study, x: str, y: str, points: int) -> list:
    """Up to ``points`` trials spread along the feasible training front of ``study`` in (``x``,
    ``y``), both minimised, chosen at evenly spaced ranks of the front sorted by ``x``."""
    import numpy as np

    from ..tuning.tuner import feasible_trials, trial_scores
    from .stats import pareto_front

    trials = feasible_trials(study)
    if not trials or points <= 0:
        return []
    xs = np.array([float(trial_scores(t).get(x, np.nan)) for t in trials])
    ys = np.array([float(trial_scores(t).get(y, np.nan)) for t in trials])
    front = pareto_front(xs, ys)
    if front.size == 0:
        return []
    picks = sorted(set(np.linspace(0, front.size - 1, min(points, front.size)).round().astype(int)))
    return [trials[int(front[j])] for j in picks]


def run_study(
    plan: StudyPlan,
    storage: str,
    evaluator,
    *,
    resume: bool = False,
    on_controller: Callable[[str], None] | None = None,
    on_batch=None,
) -> StudyResult:
    """Tune each controller of ``plan`` once per tuning seed in ``storage`` and evaluate all on the
    test runs.

    Parameters
    ----------
    plan : StudyPlan
        From :func:`plan_study`.
    storage : str
        An Optuna database URL.
    evaluator : fuzzyftc.campaigns.RunEvaluator
        An entered evaluator.
    resume : bool
        Continue the controllers' studies stored in ``storage``.
    on_controller, on_batch : callable, optional
        Progress: ``on_controller(label)`` before each tuning (controller and seed),
        ``on_batch(report)`` after each batch.
    """
    import pandas as pd

    from ..tuning.tuner import run_tuning, select_trial, trial_runs

    studies: dict = {}
    best: dict[str, dict[int, dict]] = {}
    free: dict[str, dict[int, dict]] = {}
    spent: dict[str, int] = {}
    seconds: dict[str, float] = {}
    for name in plan.problems:
        best[name], free[name], spent[name] = {}, {}, 0
        for seed in plan.seeds:
            if on_controller:
                on_controller(f"{name} (seed {seed})")
            problem = plan.problem_for(name, seed)
            start = time.perf_counter()
            study = run_tuning(problem, storage, evaluator, plan.trials, resume=resume, on_batch=on_batch)
            seconds[f"tune {name} seed {seed}"] = time.perf_counter() - start
            studies[name, seed] = study
            best[name][seed] = dict(select_trial(study).params)
            free[name][seed] = dict(select_trial(study, constrained=False).params)
            spent[name] += trial_runs(study)
    start = time.perf_counter()
    labels, raws = [], []

    def add(name, seed, choice, trial, params):
        for run, raw in zip(plan.test_runs, plan.test_raws(name, params)):
            raws.append(raw)
            labels.append(
                {
                    "controller": name,
                    "tuning_seed": seed,
                    "choice": choice,
                    "trial": trial,
                    "set": run.set,
                    "family": run.family,
                    "magnitude": run.magnitude,
                    "group": run.group,
                }
            )

    for name in plan.problems:
        for seed in plan.seeds:
            add(name, seed, "constrained", select_trial(studies[name, seed]).number, best[name][seed])
            add(
                name,
                seed,
                "unconstrained",
                select_trial(studies[name, seed], constrained=False).number,
                free[name][seed],
            )
    x_label, y_label = pareto_axes(plan)
    for name in plan.problems:
        for seed in plan.seeds:
            for trial in front_candidates(studies[name, seed], x_label, y_label, plan.spec.pareto_points):
                add(name, seed, "front", trial.number, dict(trial.params))
    rows = evaluator.evaluate(raws)
    frame = pd.concat([pd.DataFrame(labels), rows.drop(columns=["run", "name"])], axis=1)
    seconds["test"] = time.perf_counter() - start
    front = frame[frame["choice"] == "front"].reset_index(drop=True)
    test_rows = frame[frame["choice"] != "front"].reset_index(drop=True)
    return StudyResult(plan, studies, best, free, spent, test_rows, front, seconds)

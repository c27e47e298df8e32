"""Running a study: tune every controller on the training runs with the same budget, then evaluate
every tuned controller on the held-out test runs, all on one Dask cluster.

The tuning of each controller is a :class:`fuzzyftc.tuning.TuningProblem` (its Optuna study, named
``<study>-<controller>``, in one database); the number of trials is ``budget // training runs``
for every controller, so each receives exactly ``trials * training runs`` simulated runs. The test
runs are built from the base and the test sets only (no controller in them) and refused if any
equals a training run; each controller's best parameters are then applied to every one of them and
all are run as one batch.
"""

from __future__ import annotations

import copy
import time
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path
from typing import TYPE_CHECKING

from ..scenarios.loader import ScenarioError, apply_overrides, validate_scenario
from ..tuning.files import expand_sets, read_base
from ..tuning.problem import TuningProblem
from ..tuning.spec import TuneOptions, TuningError, digest
from .spec import StudySection

if TYPE_CHECKING:  # pragma: no cover
    import pandas as pd


@dataclass
class TestRun:
    """One held-out run: its set, family, magnitude, seed and raw scenario (without a controller)."""

    set: str
    family: str
    magnitude: float | None
    seed: int
    raw: dict


@dataclass
class StudyPlan:
    """What a study runs: one tuning problem per controller, the test runs, the trial count."""

    spec: StudySection
    base: dict
    problems: dict[str, TuningProblem]  # controller name -> its tuning problem
    controller_sets: dict[str, dict]  # controller name -> its overrides
    test_runs: list[TestRun]
    trials: int

    @property
    def train_runs(self) -> int:
        """Training runs per candidate (the same for every controller)."""
        return len(next(iter(self.problems.values())).runs)

    @property
    def chunk(self) -> int:
        """Runs per Dask task."""
        return self.spec.chunk

    def describe(self) -> str:
        """One line about what the study runs."""
        return (
            f"study {self.spec.name}: {len(self.problems)} controllers ({', '.join(self.problems)}), each tuned "
            f"for {self.trials} trials x {self.train_runs} training runs = {self.trials * self.train_runs} "
            f"simulated runs, then tested on {len(self.test_runs)} held-out runs"
        )

    def execute(self, storage: str, evaluator, **progress) -> StudyResult:
        """:func:`run_study` of this plan."""
        return run_study(self, storage, evaluator, **progress)

    def write(self, result: StudyResult, out: Path, wall_seconds: float) -> dict:
        """:func:`fuzzyftc.study.write_study` of a result of this plan."""
        from .report import write_study

        return write_study(result, out, wall_seconds)

    def closing(self, summary: dict) -> list[str]:
        """The lines the command prints at the end: the ranking and the verdict."""
        primary = summary["primary"]
        lines = [
            f"{r['rank']}. {r['controller']}: {r['failed']} of {r['runs']} failed, mean {primary} "
            f"{r[primary]:.4g} [{r[primary + '_low']:.4g}, {r[primary + '_high']:.4g}]"
            for r in summary["ranking"]
        ]
        return lines + summary["verdict"]

    def test_raws(self, controller: str, params: dict) -> list[dict]:
        """The test runs with ``controller``'s overrides and tuned ``params`` applied."""
        overrides = {**self.controller_sets[controller], **params}
        return [apply_overrides(copy.deepcopy(run.raw), dict(overrides), f"test {run.set}") for run in self.test_runs]


def scenario_identity(raw: dict, label: str) -> str:
    """The digest of a run's validated scenario without its name and description: two runs with the
    same identity simulate the same thing."""
    try:
        scenario = validate_scenario(raw, label)
    except ScenarioError as exc:
        raise TuningError(str(exc)) from None
    dumped = scenario.model_dump(mode="json")
    dumped.pop("name", None)
    dumped.pop("description", None)
    return digest(dumped)


def plan_study(spec: StudySection, folder: Path, label: str, modules: tuple[str, ...] = ()) -> StudyPlan:
    """Expand a study file into its tuning problems and test runs, checking that the test set shares
    no scenario with the training set and that the budget buys at least one trial."""
    _, base = read_base(spec.base, folder, label)
    try:
        shared = apply_overrides(copy.deepcopy(base), copy.deepcopy(spec.set), f"{label}: study.set")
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
    seen = {scenario_identity(raw, f"{label}: train {raw['name']}"): raw["name"] for raw in train}
    for run in test:
        key = scenario_identity(run.raw, f"{label}: test {run.raw['name']}")
        if key in seen:
            raise TuningError(
                f"{label}: test run {run.raw['name']!r} is the training run {seen[key]!r}; the test "
                "set must be held out (change its fault, onset, noise or seeds)"
            )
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
    return StudyPlan(spec, shared, problems, sets, test, spec.budget // len(train))


@dataclass
class StudyResult:
    """What :func:`run_study` measured."""

    plan: StudyPlan
    studies: dict  # controller -> optuna.Study
    best: dict[str, dict]  # controller -> tuned parameters
    tuning_runs: dict[str, int]  # controller -> simulated runs spent tuning
    test_rows: pd.DataFrame  # one row per (controller, test run)
    seconds: dict[str, float] = field(default_factory=dict)  # phase -> wall time


def run_study(
    plan: StudyPlan,
    storage: str,
    evaluator,
    *,
    resume: bool = False,
    on_controller: Callable[[str], None] | None = None,
    on_batch=None,
) -> StudyResult:
    """Tune each controller of ``plan`` in ``storage`` and evaluate all on the test runs.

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
        Progress: ``on_controller(name)`` before each tuning, ``on_batch(report)`` after each batch.
    """
    import pandas as pd

    from ..tuning.tuner import run_tuning, select_trial, trial_runs

    studies, best, spent, seconds = {}, {}, {}, {}
    for name, problem in plan.problems.items():
        if on_controller:
            on_controller(name)
        start = time.perf_counter()
        studies[name] = run_tuning(problem, storage, evaluator, plan.trials, resume=resume, on_batch=on_batch)
        seconds[f"tune {name}"] = time.perf_counter() - start
        best[name] = dict(select_trial(studies[name]).params)
        spent[name] = trial_runs(studies[name])
    start = time.perf_counter()
    raws, labels = [], []
    for name in plan.problems:
        for run, raw in zip(plan.test_runs, plan.test_raws(name, best[name])):
            raws.append(raw)
            labels.append({"controller": name, "set": run.set, "family": run.family, "magnitude": run.magnitude})
    rows = evaluator.evaluate(raws)
    test_rows = pd.concat([pd.DataFrame(labels), rows.drop(columns=["run", "name"])], axis=1)
    seconds["test"] = time.perf_counter() - start
    return StudyResult(plan, studies, best, spent, test_rows, seconds)

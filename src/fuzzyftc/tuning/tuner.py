"""The tuning loop: ask a batch of candidates, run them as one batch on Dask, tell their scores.

Each round asks ``batch`` trials of the Optuna study (or of nevergrad's swarm, recorded as Optuna
trials), builds every candidate's training runs, runs all of them through one
:class:`fuzzyftc.campaigns.RunEvaluator` call (chunks of runs as Dask tasks, not a process per
trial), scores each candidate from its rows and tells the study. The study lives in an Optuna
relational storage (an SQLite file, or any database URL for a cluster); every told trial is
committed there, so a stopped run loses only the batch in flight. ``resume`` continues: the trials
left running by the stop are marked failed, the trial numbers go on, and the run stops when the
study holds ``trials`` completed trials.
"""

from __future__ import annotations

import logging
from collections.abc import Callable
from dataclasses import dataclass

from ..scenarios.loader import exception_line
from .optimizers import Swarm, make_sampler, optuna_distributions
from .problem import TuningProblem
from .spec import TuningError

PROBLEM_ATTR = "fuzzyftc.problem"  # the study's user attribute holding the problem's hash
SCORES_ATTR = "scores"  # a trial's user attribute holding its monitors, runs and failed runs (one write)


@dataclass
class BatchReport:
    """What :func:`run_tuning` reports after each batch."""

    completed: int  # completed trials in the study
    total: int  # the target
    runs: int  # simulated runs of this tuning session so far
    best: list[float] | None  # best values so far (single objective: one value), or None
    batch_seconds: float


def storage_url(path_or_url: str) -> str:
    """A database URL: ``sqlite:///PATH`` for a path, a URL (``postgresql://...``) as it is."""
    return path_or_url if "://" in path_or_url else f"sqlite:///{path_or_url}"


def open_study(problem: TuningProblem, storage: str, resume: bool, sampler_seed: int | None = None):
    """Create the study in ``storage``, or with ``resume`` load it (checking it is this problem)."""
    import optuna

    optuna.logging.set_verbosity(optuna.logging.WARNING)
    logging.getLogger("optuna").setLevel(logging.WARNING)
    options = problem.options
    sampler = make_sampler(options.sampler, options.seed if sampler_seed is None else sampler_seed, options.population)
    try:
        names = optuna.study.get_all_study_names(storage=storage)
    except Exception as exc:  # an unreachable database, a bad URL
        raise TuningError(f"storage {storage}: cannot be opened: {exception_line(exc)}") from None
    if problem.name in names and not resume:
        raise TuningError(
            f"storage {storage} already holds a tuning study named {problem.name!r}; continue it "
            "with --resume, or choose another --out or --storage"
        )
    study = optuna.create_study(
        storage=storage, study_name=problem.name, sampler=sampler, directions=problem.directions, load_if_exists=True
    )
    stored = study.user_attrs.get(PROBLEM_ATTR)
    if stored is None:
        study.set_user_attr(PROBLEM_ATTR, problem.hash)
        study.set_user_attr("objectives", problem.objective_labels)
        study.set_user_attr("parameters", [p.key for p in problem.parameters])
    elif stored != problem.hash:
        raise TuningError(
            f"storage {storage}: study {problem.name!r} was made for another problem (hash "
            f"{stored[:12]}, this one {problem.hash[:12]}: the runs, parameters, objectives or "
            "sampler differ); refusing to mix their trials. Use another --out or study name"
        )
    return study


def completed_trials(study) -> list:
    """The study's completed trials (not the failed or running ones)."""
    from optuna.trial import TrialState

    return study.get_trials(deepcopy=False, states=(TrialState.COMPLETE,))


def _fail_stale(study) -> int:
    """Trials left running or waiting by a stopped run: told as failed, so the count goes on."""
    from optuna.trial import TrialState

    stale = 0
    for _ in study.get_trials(deepcopy=False, states=(TrialState.WAITING,)):
        study.tell(study.ask(), state=TrialState.FAIL)
        stale += 1
    for trial in study.get_trials(deepcopy=False, states=(TrialState.RUNNING,)):
        study.tell(trial.number, state=TrialState.FAIL)
        stale += 1
    return stale


def run_tuning(
    problem: TuningProblem,
    storage: str,
    evaluator,
    trials: int,
    *,
    resume: bool = False,
    on_start: Callable[[int, int], None] | None = None,
    on_batch: Callable[[BatchReport], None] | None = None,
):
    """Tune ``problem`` until the study in ``storage`` holds ``trials`` completed trials.

    Parameters
    ----------
    problem : TuningProblem
        Runs, parameters, objectives.
    storage : str
        A database URL (``sqlite:///tuning.db``).
    evaluator : fuzzyftc.campaigns.RunEvaluator
        An entered evaluator (its Dask cluster is up).
    trials : int
        Completed trials the study should hold at the end.
    resume : bool
        Continue the study of this name in ``storage`` (else refuse one that exists).
    on_start : callable, optional
        ``on_start(completed, stale)`` once the study is open.
    on_batch : callable, optional
        Called with a :class:`BatchReport` after each batch.

    Returns
    -------
    optuna.Study
    """
    import time

    from optuna.trial import TrialState

    study = open_study(problem, storage, resume)
    stale = _fail_stale(study)
    options = problem.options
    swarm = None
    if options.sampler == "pso":
        swarm = Swarm(
            problem.parameters,
            options.seed,
            options.batch,
            options.population,
            maximize=problem.directions[0] == "maximize",
        )
        swarm.restore(completed_trials(study))
    distributions = optuna_distributions(problem.parameters)
    done = len(completed_trials(study))
    if on_start:
        on_start(done, stale)
    simulated = 0
    while done < trials:
        start = time.perf_counter()
        asked = []
        for _ in range(min(options.batch, trials - done)):
            if swarm is not None:
                candidate, params = swarm.propose()
                study.enqueue_trial(params)
                trial = study.ask(distributions)
                swarm.asked(trial.number, candidate)
            else:
                trial = study.ask(distributions)
            asked.append(trial)
        runs = [raw for trial in asked for raw in problem.candidate_runs(trial.params)]
        per_trial = len(problem.runs)
        try:
            rows = evaluator.evaluate(runs, measure=problem.measure)
            scored = [
                problem.scores(rows.iloc[j * per_trial : (j + 1) * per_trial].reset_index(drop=True))
                for j in range(len(asked))
            ]
        except BaseException:
            for trial in asked:  # nothing of this batch is told: its trials are not counted
                study.tell(trial, state=TrialState.FAIL)
            raise
        for trial, (values, attrs) in zip(asked, scored):
            trial.set_user_attr(SCORES_ATTR, attrs)  # one database write, not one per attribute
            study.tell(trial, values)
            if swarm is not None:
                swarm.tell(trial.number, values[0])
        simulated += len(runs)
        done += len(asked)
        if on_batch:
            on_batch(BatchReport(done, trials, simulated, best_values(study), time.perf_counter() - start))
    return study


def best_values(study) -> list[float] | None:
    if len(study.directions) > 1:
        return None
    try:
        return [study.best_value]
    except ValueError:  # no completed trial yet
        return None


def select_trial(study):
    """The trial a tuning run hands on: the best one for one objective; for several, the knee of
    the Pareto front (the front's trial closest to the ideal point once each objective is scaled
    to [0, 1] over the front, a choice that does not depend on the objectives' units)."""
    if len(study.directions) == 1:
        return study.best_trial
    front = study.best_trials
    if not front:
        raise TuningError(f"study {study.study_name!r}: no completed trial")
    import numpy as np

    values = np.array([t.values for t in front], dtype=float)
    signs = np.array([1.0 if d.name == "MINIMIZE" else -1.0 for d in study.directions])
    values = values * signs
    low, high = values.min(axis=0), values.max(axis=0)
    scaled = (values - low) / np.where(high > low, high - low, 1.0)
    distance = np.sqrt((scaled**2).sum(axis=1))
    return front[int(np.argmin(distance))]


def trial_runs(study) -> int:
    """Simulated runs the study's completed trials used (their ``runs`` attribute)."""
    return int(sum(trial_scores(t).get("runs", 0) for t in completed_trials(study)))


def trial_scores(trial) -> dict:
    """What a trial recorded beside its values: monitors, ``runs``, ``failed_runs`` (and any
    attribute a custom score adds)."""
    return trial.user_attrs.get(SCORES_ATTR, {})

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

import functools
import logging
from collections.abc import Callable
from dataclasses import dataclass

from ..scenarios.loader import exception_line
from .optimizers import Swarm, make_sampler, optuna_distributions
from .problem import VIOLATIONS, TuningProblem, feasible, penalised
from .spec import TuningError

PROBLEM_ATTR = "fuzzyftc.problem"  # the study's user attribute holding the problem's hash
SCORES_ATTR = "scores"  # a trial's user attribute holding its monitors, runs and failed runs (one write)
#: samplers that see a penalised objective: they do not read the constraints Optuna records
#: (TPE and NSGA-II do: Trial.set_constraint, feasible when every value is <= 0)
PENALISED = ("cmaes", "pso")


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


@functools.cache
def _rdb_storage(url: str):
    """One Optuna storage per URL and process; an SQLite file in write-ahead-log mode with
    ``synchronous = NORMAL``: a commit no longer waits for the disk twice (a killed process still
    leaves a consistent database, only a power cut may lose the last trials; measured: a trial's
    storage work 0.12 s -> 0.07 s with twelve parameters)."""
    import optuna

    storage = optuna.storages.RDBStorage(url)
    if url.startswith("sqlite:"):
        import sqlalchemy

        def pragmas(connection, _record):
            connection.execute("PRAGMA synchronous=NORMAL")

        with storage.engine.connect() as connection:
            connection.exec_driver_sql("PRAGMA journal_mode=WAL")  # kept by the file
        sqlalchemy.event.listen(storage.engine, "connect", pragmas)
        storage.engine.dispose()  # the pooled connections are made again, with the pragma
    return storage


def open_study(problem: TuningProblem, storage: str, resume: bool, sampler_seed: int | None = None):
    """Create the study in ``storage``, or with ``resume`` load it (checking it is this problem)."""
    import optuna

    optuna.logging.set_verbosity(optuna.logging.WARNING)
    logging.getLogger("optuna").setLevel(logging.WARNING)
    options = problem.options
    sampler = make_sampler(options.sampler, options.seed if sampler_seed is None else sampler_seed, options.population)
    try:
        rdb = _rdb_storage(storage)
        names = optuna.study.get_all_study_names(storage=rdb)
    except Exception as exc:  # an unreachable database, a bad URL
        raise TuningError(f"storage {storage}: cannot be opened: {exception_line(exc)}") from None
    if problem.name in names and not resume:
        raise TuningError(
            f"storage {storage} already holds a tuning study named {problem.name!r}; continue it "
            "with --resume, or choose another --out or --storage"
        )
    study = optuna.create_study(
        storage=rdb, study_name=problem.name, sampler=sampler, directions=problem.directions, load_if_exists=True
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
            if options.sampler in PENALISED:
                values = penalised(values, attrs, options)
            else:
                for constraint, violation in zip(options.constraints, attrs.get(VIOLATIONS, ())):
                    trial.set_constraint(constraint.label, violation)  # read by TPE and NSGA-II
            study.tell(trial, values)
            if swarm is not None:
                swarm.tell(trial.number, values[0])
        simulated += len(runs)
        done += len(asked)
        if on_batch:
            on_batch(BatchReport(done, trials, simulated, best_values(study), time.perf_counter() - start))
    return study


def best_values(study) -> list[float] | None:
    """The best (feasible, where there are constraints) objective value so far, for progress."""
    if len(study.directions) > 1 or not completed_trials(study):
        return None
    return objective_values(study, select_trial(study))


def objective_values(study, trial) -> list[float]:
    """A trial's objective values as scored, before any penalty a sampler was told
    (:func:`~fuzzyftc.tuning.problem.penalised`)."""
    labels = study.user_attrs.get("objectives") or []
    scores = trial_scores(trial)
    if labels and all(label in scores for label in labels):
        return [float(scores[label]) for label in labels]
    return list(trial.values)


def feasible_trials(study) -> list:
    """The completed trials that meet every constraint (all of them when there are none)."""
    return [t for t in completed_trials(study) if feasible(trial_scores(t))]


def total_violation(trial) -> float:
    """The sum of a trial's positive constraint violations (0 for a feasible trial)."""
    return float(sum(max(0.0, v) for v in trial_scores(trial).get(VIOLATIONS, ())))


def candidate_pool(study, constrained: bool = True) -> list:
    """The completed trials a choice is made from: with ``constrained``, the feasible ones (if
    none is feasible, those of least total violation); else all."""
    trials = completed_trials(study)
    if not trials:
        raise TuningError(f"study {study.study_name!r}: no completed trial")
    if not constrained:
        return trials
    pool = [t for t in trials if feasible(trial_scores(t))]
    if pool:
        return pool
    least = min(total_violation(t) for t in trials)
    return [t for t in trials if total_violation(t) == least]


def pareto_trials(study, constrained: bool = True) -> list:
    """The non-dominated trials of :func:`candidate_pool` in their objectives as scored, in trial order."""
    pool = candidate_pool(study, constrained)
    values = _minimised(study, pool)
    return [t for j, t in enumerate(pool) if not _dominated(values, j)]


def _minimised(study, trials):
    import numpy as np

    signs = np.array([1.0 if d.name == "MINIMIZE" else -1.0 for d in study.directions])
    return np.array([objective_values(study, t) for t in trials], dtype=float).reshape(len(trials), -1) * signs


def select_trial(study, constrained: bool = True):
    """The trial a tuning run hands on: among :func:`candidate_pool` (the feasible trials), the
    best one for one objective; for several, the knee of their Pareto front (the front's trial
    closest to the ideal point once each objective is scaled to [0, 1] over the front, a choice
    that does not depend on the objectives' units). Values are compared as scored, not as
    penalised for a sampler. ``constrained = False`` ignores the constraints (the unconstrained
    choice from the same trials)."""
    import numpy as np

    if len(study.directions) == 1:
        pool = candidate_pool(study, constrained)
        return pool[int(np.argmin(_minimised(study, pool)[:, 0]))]  # the first of equal values, as Optuna's
    front = pareto_trials(study, constrained)
    points = _minimised(study, front)
    low, high = points.min(axis=0), points.max(axis=0)
    scaled = (points - low) / np.where(high > low, high - low, 1.0)
    return front[int(np.argmin(np.sqrt((scaled**2).sum(axis=1))))]


def _dominated(values, j: int) -> bool:
    """Whether row ``j`` of ``values`` (minimised) is dominated by another row."""
    return bool((((values <= values[j]).all(axis=1)) & ((values < values[j]).any(axis=1))).any())


def trial_runs(study) -> int:
    """Simulated runs the study's completed trials used (their ``runs`` attribute)."""
    return int(sum(trial_scores(t).get("runs", 0) for t in completed_trials(study)))


def trial_scores(trial) -> dict:
    """What a trial recorded beside its values: monitors, ``runs``, ``failed_runs`` (and any
    attribute a custom score adds)."""
    return trial.user_attrs.get(SCORES_ATTR, {})

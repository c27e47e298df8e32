"""Tuning controllers: parameters searched by Optuna (TPE, CMA-ES, NSGA-II) or nevergrad's particle
swarm, each candidate scored over a set of runs evaluated as batches on the campaign engine (Dask).

::

    from fuzzyftc.campaigns import RunEvaluator
    from fuzzyftc.tuning import load_problem, run_tuning, select_trial
    problem, spec = load_problem("tune.toml")
    with RunEvaluator(workers=2) as evaluator:
        study = run_tuning(problem, "sqlite:///tuning.db", evaluator, spec.trials)
    select_trial(study).params

The modules: :mod:`.spec` (the tuning file), :mod:`.problem` (runs and scores), :mod:`.optimizers`
(samplers and the swarm), :mod:`.tuner` (the loop), :mod:`.files` (reading and writing),
:mod:`.command` (``fuzzyftc tune``).
"""

from typing import TYPE_CHECKING

from ..lazy_imports import lazy_entries

if TYPE_CHECKING:  # the same names for static readers (type checkers, the API reference)
    from .files import load_problem, trials_frame, write_outputs
    from .problem import TuningProblem, available_metrics, score_rows
    from .spec import Objective, Parameter, TuneOptions, TuningError, read_tune_file
    from .tuner import completed_trials, open_study, run_tuning, select_trial, storage_url, trial_runs

# imported on first use (fuzzyftc.lazy_imports): `fuzzyftc run` does not load what this package needs
__getattr__ = lazy_entries(
    __name__,
    {
        "load_problem": "files",
        "trials_frame": "files",
        "write_outputs": "files",
        "TuningProblem": "problem",
        "available_metrics": "problem",
        "score_rows": "problem",
        "Objective": "spec",
        "Parameter": "spec",
        "TuneOptions": "spec",
        "TuningError": "spec",
        "read_tune_file": "spec",
        "completed_trials": "tuner",
        "open_study": "tuner",
        "run_tuning": "tuner",
        "select_trial": "tuner",
        "storage_url": "tuner",
        "trial_runs": "tuner",
    },
)

__all__ = [
    "Objective",
    "Parameter",
    "TuneOptions",
    "TuningError",
    "TuningProblem",
    "available_metrics",
    "completed_trials",
    "load_problem",
    "open_study",
    "read_tune_file",
    "run_tuning",
    "score_rows",
    "select_trial",
    "storage_url",
    "trial_runs",
    "trials_frame",
    "write_outputs",
]

"""Comparative studies: controllers tuned with the same budget on a training set of faults, tested on
faults they never saw, ranked with bootstrap intervals, and a verdict written from the tables.

::

    from fuzzyftc.campaigns import RunEvaluator
    from fuzzyftc.study import plan_study, read_study_file, run_study, write_study
    plan = plan_study(read_study_file("studies/default.toml"), Path("studies"), "default")
    with RunEvaluator(workers=2) as evaluator:
        result = run_study(plan, "sqlite:///study.db", evaluator)
    write_study(result, Path("out/study"), wall_seconds=0.0)

The modules: :mod:`.spec` (the study file), :mod:`.run` (tuning and testing), :mod:`.stats`
(tables, intervals, verdict), :mod:`.figures`, :mod:`.report` (the folder and ``report.html``),
:mod:`.claims` (the paper's-claims study), :mod:`.command` (``fuzzyftc study``).
"""

from typing import TYPE_CHECKING

from ..lazy_imports import lazy_entries

if TYPE_CHECKING:  # the same names for static readers (type checkers, the API reference)
    from .report import write_study
    from .result import StudyResult
    from .run import StudyPlan, plan_study, run_study, scenario_identity
    from .spec import StudySection, read_study_file
    from .stats import paired_comparison, ranking, stratified_bootstrap, verdict

# imported on first use (fuzzyftc.lazy_imports): `fuzzyftc run` does not load what this package needs
__getattr__ = lazy_entries(
    __name__,
    {
        "write_study": "report",
        "StudyPlan": "run",
        "StudyResult": "result",
        "plan_study": "run",
        "run_study": "run",
        "scenario_identity": "run",
        "StudySection": "spec",
        "read_study_file": "spec",
        "paired_comparison": "stats",
        "stratified_bootstrap": "stats",
        "ranking": "stats",
        "verdict": "stats",
    },
)

__all__ = [
    "StudyPlan",
    "StudyResult",
    "StudySection",
    "paired_comparison",
    "plan_study",
    "ranking",
    "read_study_file",
    "run_study",
    "scenario_identity",
    "stratified_bootstrap",
    "verdict",
    "write_study",
]

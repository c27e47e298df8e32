"""What a comparative study measured (:class:`StudyResult`), read by its report."""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import TYPE_CHECKING, Any

if TYPE_CHECKING:  # pragma: no cover
    import pandas as pd


@dataclass
class StudyResult:
    """What :func:`run_study` measured."""

    plan: Any  # the StudyPlan it ran (fuzzyftc.study.run)
    studies: dict  # (controller, tuning seed) -> optuna.Study
    best: dict[str, dict[int, dict]]  # controller -> tuning seed -> parameters chosen under the constraints
    unconstrained: dict[str, dict[int, dict]]  # controller -> tuning seed -> the best ignoring them
    tuning_runs: dict[str, int]  # controller -> simulated runs spent tuning (all seeds)
    test_rows: pd.DataFrame  # one row per (controller, tuning seed, choice, test run)
    front_rows: pd.DataFrame | None = None  # the Pareto candidates on the test set (choice "front")
    seconds: dict[str, float] = field(default_factory=dict)  # phase -> wall time


def pareto_axes(plan) -> tuple[str, str]:
    """The Pareto fronts' axes (trial attribute labels): the first objective against the first
    monitor (else the first constraint, else the objective again)."""
    options = next(iter(plan.problems.values())).options
    second = [*options.monitors, *options.constraints]
    first = options.objectives[0].label
    return first, (second[0].label if second else first)

"""A tuning problem: the runs a candidate is scored on, its parameters, and how runs become objectives.

A candidate is a mapping ``{key: value}`` of the tuned parameters; its runs are the problem's
training runs (raw scenario mappings) with those values applied as overrides
(:func:`fuzzyftc.scenarios.loader.apply_overrides`). Its score is computed from the runs' metric
rows (:func:`score_rows`): per run, the weighted sum of each objective's terms; over the runs, the
objective's statistic; a run that diverged, raised, or whose value is not finite counts as
``failure``.
"""

from __future__ import annotations

import copy
from collections.abc import Callable
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from ..metrics import available_metrics
from ..scenarios.loader import ScenarioError, apply_overrides, validate_scenario
from .spec import Direction, Objective, Parameter, TuneOptions, TuningError, digest, statistic

#: how a metric without an output prefix combines the outputs' (or inputs') columns: ``across``
_ACROSS: dict[str, Callable[..., np.ndarray]] = {"max": np.max, "mean": np.mean, "sum": np.sum}


def metric_columns(metric: str, columns) -> list[str]:
    """The columns a term's metric reads: the column itself, or that metric of every output or input."""
    if metric in columns:
        return [metric]
    return sorted(c for c in columns if "." in c and c.split(".", 1)[1] == metric)


def run_values(rows, objective: Objective, failure: float) -> np.ndarray:
    """The objective's value for each run (row) of ``rows``: ``failure`` where the run did not
    complete or the value is not finite."""
    total = np.zeros(len(rows))
    for term in objective.all_terms:
        columns = metric_columns(term.column, rows.columns)
        if not columns:
            raise TuningError(
                f"metric {term.column!r}: not a metric of these runs; they have: "
                f"{', '.join(sorted({c.split('.', 1)[1] for c in rows.columns if '.' in c}))}"
            )
        values = rows[columns].apply(lambda c: c.astype(float)).to_numpy(dtype=float)
        combined = _ACROSS[objective.across](values, axis=1)
        with np.errstate(all="ignore"):
            total = total + term.weight * combined**term.power
    completed = (rows["outcome"] == "completed").to_numpy()
    return np.where(completed & np.isfinite(total), total, failure)


#: the attribute of a trial's scores holding its constraint violations (``value - max`` each)
VIOLATIONS = "violations"


def score_rows(rows, options: TuneOptions) -> tuple[list[float], dict[str, Any]]:
    """``(objective values, attributes)`` of one candidate from its runs' rows: the values in the
    order of ``options.objectives``; the attributes hold every objective, monitor and constraint
    by label, the constraints' violations (``value - max``: positive where violated) under
    :data:`VIOLATIONS`, the number of runs and of failed runs (diverged or raised)."""
    values: list[float] = []
    attrs: dict[str, Any] = {}
    for j, objective in enumerate([*options.objectives, *options.monitors, *options.constraints]):
        value = statistic(run_values(rows, objective, options.failure), objective.statistic)
        attrs[objective.label] = value
        if j < len(options.objectives):
            values.append(value)
    attrs[VIOLATIONS] = [attrs[c.label] - c.max for c in options.constraints]
    attrs["runs"] = int(len(rows))
    attrs["failed_runs"] = int((rows["outcome"] != "completed").sum())
    return values, attrs


def feasible(attrs: dict) -> bool:
    """Whether a candidate's scores meet every constraint (no violation above 0; none given: yes)."""
    return all(v <= 0.0 for v in attrs.get(VIOLATIONS, ()))


def penalised(values: list[float], attrs: dict, options: TuneOptions) -> list[float]:
    """The objective values a sampler without native constraints sees (CMA-ES, the swarm):
    ``value + failure * sum_j max(0, violation_j / max(|max_j|, 1e-12))`` (minimised; subtracted
    for an objective maximised). An infeasible candidate is thus worse than any feasible one of
    a sane objective, and less infeasible ones are better: the search is pulled into the
    feasible set. Rank-based methods (CMA-ES) see only the order."""
    excess = sum(max(0.0, v) / max(abs(c.max), 1e-12) for v, c in zip(attrs.get(VIOLATIONS, ()), options.constraints))
    if not excess:
        return list(values)
    signs = [1.0 if o.direction == "minimize" else -1.0 for o in options.objectives]
    return [v + s * options.failure * excess for v, s in zip(values, signs)]


@dataclass
class TuningProblem:
    """What a tuning run searches and how a candidate is scored.

    Parameters
    ----------
    name : str
        The Optuna study name.
    base : dict
        The raw scenario a best candidate is written from (``best.toml``): the base with the
        shared overrides.
    runs : list of dict
        The training runs, raw scenario mappings with their ``name`` and ``seed``.
    parameters : list of Parameter
        The tuned keys and their ranges.
    options : TuneOptions
        Sampler, batch, objectives, monitors, failure value.
    modules : tuple of str
        Modules that register plants or controllers (imported on the workers).
    measure : callable, optional
        A module-level ``measure(result) -> dict`` run on each full trajectory on the workers
        (the claims study); default: metrics only.
    score : callable, optional
        ``score(rows) -> (values, attributes)`` in place of :func:`score_rows`.
    """

    name: str
    base: dict
    runs: list[dict]
    parameters: list[Parameter]
    options: TuneOptions
    modules: tuple[str, ...] = ()
    measure: Callable | None = None
    score: Callable | None = None
    identity_extra: dict = field(default_factory=dict)

    @property
    def directions(self) -> list[Direction]:
        """``minimize`` or ``maximize`` per objective."""
        return [o.direction for o in self.options.objectives]

    @property
    def objective_labels(self) -> list[str]:
        """The objectives' names, in order."""
        return [o.label for o in self.options.objectives]

    def identity(self) -> dict:
        """Everything a trial's value depends on (not the number of trials): a resumed tuning run
        must match it."""
        return {
            "runs": self.runs,
            "parameters": [p.model_dump(mode="json") for p in self.parameters],
            "options": self.options.model_dump(mode="json"),
            "modules": list(self.modules),
            "measure": getattr(self.measure, "__qualname__", None),
            **self.identity_extra,
        }

    @property
    def hash(self) -> str:
        """SHA-256 of :meth:`identity`: what a stored study is checked against."""
        return digest(self.identity())

    def candidate_runs(self, params: dict) -> list[dict]:
        """The training runs with the candidate's values applied."""
        return [apply_overrides(copy.deepcopy(raw), dict(params), raw.get("name", "run")) for raw in self.runs]

    def candidate_scenario(self, params: dict, name: str | None = None):
        """The base scenario with the candidate's values, validated (what ``best.toml`` holds)."""
        raw = apply_overrides(copy.deepcopy(self.base), dict(params), "best candidate")
        if name:
            raw["name"] = name
        return validate_scenario(raw, "best candidate")

    def scores(self, rows) -> tuple[list[float], dict]:
        """``(objective values, attributes)`` of one candidate from its runs' rows."""
        return (self.score or (lambda r: score_rows(r, self.options)))(rows)

    def check(self) -> None:
        """Refuse, before any run, a parameter key, range or metric the training scenarios do not
        have: each training run is validated with every parameter in the middle of its range, the
        first one also with each parameter in turn at its other checked values
        (:meth:`Parameter.checked_values`: both ends; a float at a fraction), and each objective's
        metrics are looked up in what the runs report."""
        if not self.runs:
            raise TuningError(f"{self.name}: no training runs")
        middle = {p.key: p.from_unit(0.5) for p in self.parameters}
        for j, raw in enumerate(self.runs):
            label = str(raw.get("name", "run"))
            scenario = self._validated(raw, middle, label)
            if j == 0:
                for parameter in self.parameters:
                    for what, value in parameter.checked_values()[1:]:
                        where = f"{label}: parameter {parameter.key} = {value!r} ({what})"
                        self._validated(raw, {**middle, parameter.key: value}, where)
            if self.score is not None:
                continue
            names = available_metrics(scenario)
            for objective in [*self.options.objectives, *self.options.monitors, *self.options.constraints]:
                for term in objective.all_terms:
                    if not metric_columns(term.column, names):
                        suffixes = sorted({n.split(".", 1)[1] for n in names})
                        raise TuningError(
                            f"{label}: objective {objective.label!r}: metric {term.column!r} is not "
                            f"reported by this run; it reports {', '.join(sorted(names))} "
                            f"(or without prefix: {', '.join(suffixes)})"
                        )

    @staticmethod
    def _validated(raw: dict, values: dict, label: str):
        try:
            return validate_scenario(apply_overrides(copy.deepcopy(raw), dict(values), label), label)
        except ScenarioError as exc:
            raise TuningError(str(exc)) from None

"""The tuning file: which parameters, within which bounds, against which objectives, over which runs.

A tuning file is TOML with one ``[tune]`` table::

    [tune]
    base = "paper-case3"            # a preset or a scenario file (relative to the tuning file)
    set = { "actuator.limit" = 50.0, "controller.kind" = "pid" }   # shared by every run
    sampler = "tpe"                 # tpe, cmaes, nsga2, pso (nevergrad), random
    trials = 200                    # candidates evaluated in all
    batch = 8                       # candidates asked at once and run as one batch on Dask
    seed = 1

    [[tune.parameters]]
    key = "controller.kp"           # a dotted scenario key, as for `fuzzyftc run --set`
    low = 1.0
    high = 500.0
    log = true                      # sample log(kp) uniformly: for gains spanning decades

    [[tune.objectives]]
    metric = "rmse"                 # the worst output's rmse of each run (or y1.rmse: one column)
    statistic = "mean"              # over the runs: mean, median, max, min, std or p95 (any pNN)

    [[tune.scenarios]]              # the runs each candidate is scored on (default: the base)
    name = "bias-3"
    set = { "faults.0.value" = 3.0 }
    seeds = [1, 2, 3]

An objective's value for one run is ``sum_j weight_j m_j^power_j`` over its terms (``metric``
alone is one term of weight 1 and power 1); a metric without an output prefix (``rmse``,
``energy``) is combined over the outputs or inputs by ``across`` (default ``max``: the worst).
A run that diverged, raised, or whose value is not finite (a ``recovery_time`` of ``inf``) takes
the value ``failure`` (default 1e6), so that the optimiser sees it as bad and goes on. Validated
once at the boundary (pydantic) with messages naming the key, the value and what is allowed.
"""

from __future__ import annotations

import math
import re
from collections.abc import Callable
from pathlib import Path
from typing import Any, Literal, get_args

import numpy as np
from pydantic import BaseModel, ConfigDict, Field, ValidationError, model_validator

from ..campaigns.spec import CampaignError
from ..campaigns.spec import digest as digest  # what identifies a tuning problem (tuning.problem, study.run)
from ..config_types import Count, Real

Sampler = Literal["tpe", "cmaes", "nsga2", "pso", "random"]
SAMPLERS = get_args(Sampler)
Direction = Literal["minimize", "maximize"]
SINGLE_OBJECTIVE_SAMPLERS = ("cmaes", "pso")
STATISTIC = re.compile(r"^(mean|median|max|min|std|p(\d{1,2}(\.\d+)?))$")
DEFAULT_FAILURE = 1e6


class TuningError(CampaignError):
    """A tuning or study file that cannot be read, or a tuning run that cannot continue; the
    message names the key (a :class:`~fuzzyftc.ScenarioError`, so exit code 2 on the command line)."""


class Table(BaseModel):
    model_config = ConfigDict(extra="forbid", allow_inf_nan=False, frozen=True)


class Parameter(Table):
    """One ``[[tune.parameters]]`` entry: a scenario key and the range it is searched in."""

    key: str = Field(min_length=1, description="a dotted scenario key (controller.kp, controller.K.0, ...)")
    type: Literal["float", "int", "choice"] = Field("float", description="float, int, or choice of values")
    low: Real | None = Field(None, description="lower bound (float, int)")
    high: Real | None = Field(None, description="upper bound (float, int)")
    log: bool = Field(False, description="search log(value) uniformly (float, int; needs low > 0)")
    values: list[Any] | None = Field(None, description="choice: the values")

    @model_validator(mode="after")
    def _range(self):
        if self.type == "choice":
            if not self.values:
                raise ValueError(f"{self.key}: a choice needs a non-empty 'values'")
            if self.low is not None or self.high is not None or self.log:
                raise ValueError(f"{self.key}: a choice takes 'values' only, not low, high or log")
            if any(not isinstance(v, (str, int, float, bool)) for v in self.values):
                raise ValueError(f"{self.key}: choice values must be numbers, strings or booleans")
            return self
        if self.values is not None:
            raise ValueError(f"{self.key}: 'values' is for type = 'choice'; a {self.type} takes low and high")
        if self.low is None or self.high is None:
            raise ValueError(f"{self.key}: a {self.type} parameter needs 'low' and 'high'")
        if not self.low < self.high:
            raise ValueError(f"{self.key}: low = {self.low:g} must be < high = {self.high:g}")
        if self.log and not self.low > 0:
            raise ValueError(f"{self.key}: log = true needs low > 0, got {self.low:g}")
        if not math.isfinite(self.high - self.low):
            raise ValueError(
                f"{self.key}: high - low = {self.high:g} - ({self.low:g}) overflows; give a range of finite width"
            )
        if self.type == "int" and not (float(self.low).is_integer() and float(self.high).is_integer()):
            raise ValueError(f"{self.key}: an int parameter needs integer bounds, got {self.low:g} and {self.high:g}")
        return self

    def bounds(self) -> tuple[float, float]:
        """``(low, high)`` of a float or int parameter (its validator requires both)."""
        if self.low is None or self.high is None:
            raise TuningError(f"{self.key}: a {self.type} parameter needs 'low' and 'high'")
        return self.low, self.high

    def choices(self) -> list[Any]:
        """The ``values`` of a choice parameter (its validator requires them)."""
        if self.values is None:
            raise TuningError(f"{self.key}: a choice needs a non-empty 'values'")
        return self.values

    def from_unit(self, u: float):
        """The value at ``u`` in [0, 1] of the search space (linear, or logarithmic with ``log``)."""
        u = min(max(float(u), 0.0), 1.0)
        if self.type == "choice":
            values = self.choices()
            return values[min(int(u * len(values)), len(values) - 1)]
        low, high = self.bounds()
        if self.log:
            value = math.exp(math.log(low) + u * (math.log(high) - math.log(low)))
        else:
            value = low + u * (high - low)
        if self.type == "int":
            return int(min(max(round(value), low), high))
        return min(max(value, low), high)

    def checked_values(self) -> list[tuple[str, Any]]:
        """``(what, value)`` checked against the scenario before any trial: the middle, both ends,
        and for a float a value that is not a whole number (a float range on a key that takes
        integers is refused before a sampler draws 2.5 for it); every value of a choice."""
        if self.type == "choice":
            return [(f"choice {j}", v) for j, v in enumerate(self.choices())]
        low, high = self.bounds()
        values = [
            ("the middle of its range", self.from_unit(0.5)),
            ("the low end of its range", low),
            ("the high end of its range", high),
        ]
        if self.type == "float":
            fractional = [v for v in map(self.from_unit, (0.5, 0.25, 0.75, 1 / 3)) if not float(v).is_integer()]
            what = 'not a whole number; a key that takes only whole numbers needs type = "int"'
            values += [(what, fractional[0])] if fractional else []
        return values

    def to_unit(self, value) -> float:
        """The inverse of :meth:`from_unit` (a choice maps to the middle of its interval)."""
        if self.type == "choice":
            values = self.choices()
            return (values.index(value) + 0.5) / len(values)
        low, high = self.bounds()
        if self.log:
            return (math.log(value) - math.log(low)) / (math.log(high) - math.log(low))
        return (value - low) / (high - low)


#: the metric windows of :mod:`fuzzyftc.metrics` an objective or constraint may name
Window = Literal["whole", "transient", "steady", "before_fault", "after_fault", "last_quarter"]


def windowed(metric: str, window: str | None) -> str:
    """The metric's name over ``window`` (:data:`fuzzyftc.metrics.WINDOW_SUFFIX`): ``rmse`` over
    ``after_fault`` is ``rmse_after_fault``; no window or ``whole``: the metric itself."""
    return metric if window in (None, "whole") else f"{metric}_{window}"


class Term(Table):
    """One term ``weight * metric^power`` of an objective."""

    metric: str = Field(min_length=1, description="a metric: y1.rmse (one column) or rmse (combined over outputs)")
    window: Window | None = Field(None, description="the window it is taken over (default: the objective's)")
    weight: Real = Field(1.0, description="its weight")
    power: Real = Field(1.0, description="its power")

    @property
    def column(self) -> str:
        """The metric over its window: what the rows are read for (``rmse_after_fault``)."""
        return windowed(self.metric, self.window)


class Objective(Table):
    """One ``[[tune.objectives]]`` entry (or a ``monitors`` entry: computed and recorded, not optimised)."""

    name: str | None = Field(None, description="its name in tables (default: the metric and statistic)")
    metric: str | None = Field(None, description="a metric: y1.rmse (one column) or rmse (over outputs, see across)")
    terms: list[Term] | None = Field(None, description="or a weighted sum of metrics, weight * metric^power")
    window: Window | None = Field(
        None,
        description="the window its metrics are taken over: whole (default), transient, steady, before_fault, "
        "after_fault or last_quarter",
    )
    statistic: str = Field("mean", description="over the runs: mean, median, max, min, std or pNN (a percentile)")
    across: Literal["max", "mean", "sum"] = Field(
        "max",
        description="how a metric without an output prefix combines the outputs (or inputs): the worst, mean or sum",
    )
    direction: Direction = Field("minimize", description="minimize or maximize")

    @model_validator(mode="after")
    def _one_way(self):
        if (self.metric is None) == (self.terms is None):
            raise ValueError("give 'metric' or 'terms' (a list of {metric, weight, power}), not both")
        if self.terms is not None and not self.terms:
            raise ValueError("'terms' is empty")
        if not STATISTIC.match(self.statistic) or (self.statistic.startswith("p") and float(self.statistic[1:]) > 100):
            raise ValueError(
                f"statistic = {self.statistic!r}: allowed: mean, median, max, min, std, or pNN "
                "with NN a percentile from 0 to 100 (p95)"
            )
        return self

    @property
    def all_terms(self) -> list[Term]:
        """Its terms (``metric`` alone: one term of weight and power 1), each with its window
        (a term's own, else the objective's)."""
        terms = list(self.terms) if self.terms is not None else [Term(metric=self.metric)]
        return [t if t.window is not None else t.model_copy(update={"window": self.window}) for t in terms]

    @property
    def label(self) -> str:
        """Its name in tables: ``name``, or the statistic of its terms (``mean(y1.rmse)``)."""
        return self.name or self.formula

    @property
    def formula(self) -> str:
        """The statistic of its terms, ``mean(y1.rmse_after_fault)``."""
        return f"{self.statistic}({' + '.join(_term_label(t) for t in self.all_terms)})"


def _term_label(term: Term) -> str:
    text = term.column if term.power == 1 else f"{term.column}^{term.power:g}"
    return text if term.weight == 1 else f"{term.weight:g} {text}"


class Constraint(Objective):
    """One ``[[tune.constraints]]`` entry: ``statistic`` over the training runs of a metric (or
    weighted sum of metrics) over its ``window`` must stay at or below ``max``.

    A candidate that violates a constraint is never chosen while a feasible one exists. TPE and
    NSGA-II take the constraints natively (Optuna's ``Trial.set_constraint``: the violation
    ``value - max`` of each, feasible when none is positive); CMA-ES and the particle swarm see a
    penalised objective (:func:`fuzzyftc.tuning.problem.penalised`); random sampling ignores
    them and only the choice of the best respects them.
    """

    statistic: str = Field("max", description="over the training runs (default max: every run within the limit)")
    max: Real = Field(description="the largest value allowed")
    direction: Literal["minimize"] = Field("minimize", description="constraints bound a value from above")

    @property
    def label(self) -> str:
        """Its name in tables: ``name``, or ``statistic(metric) <= max``."""
        return self.name or f"{self.formula} <= {self.max:g}"


class ScenarioSet(Table):
    """One ``[[tune.scenarios]]`` entry: overrides of the base and the seeds to run them with."""

    name: str = Field(min_length=1, description="its name")
    set: dict[str, Any] = Field(default_factory=dict, description="overrides of the base scenario")
    seeds: list[Count] | None = Field(None, description="seeds of its runs (default: the base scenario's seed)")

    @model_validator(mode="after")
    def _seeds(self):
        if self.seeds is not None and (not self.seeds or any(s < 0 for s in self.seeds)):
            raise ValueError(f"{self.name}: seeds = {self.seeds}: give a non-empty list of integers >= 0")
        if self.seeds is not None and len(set(self.seeds)) != len(self.seeds):
            raise ValueError(f"{self.name}: seeds = {self.seeds}: a seed is given twice")
        return self


class TuneOptions(Table):
    """What the search does: sampler, budget, batching, seed (shared by tuning and study files)."""

    sampler: Sampler = Field(
        "tpe",
        description="tpe, cmaes (one objective), nsga2 (Pareto fronts), "
        "pso (particle swarm, nevergrad; one objective) or random",
    )
    batch: Count = Field(8, ge=1, le=1024, description="candidates asked at once and evaluated as one batch, 1 to 1024")
    population: Count | None = Field(
        None, ge=2, le=10_000, description="population of cmaes, nsga2 and pso (default: the library's)"
    )
    seed: Count = Field(0, ge=0, le=2**32 - 1, description="seed of the sampler, 0 to 2^32 - 1")
    chunk: Count = Field(16, ge=1, description="runs per Dask task, >= 1")
    failure: Real = Field(
        DEFAULT_FAILURE, description="the value of a run that diverged, raised or has a non-finite metric"
    )
    objectives: list[Objective] = Field(min_length=1, description="what is optimised (two or more: a Pareto front)")
    monitors: list[Objective] = Field(
        default_factory=list, description="computed and recorded per candidate, not optimised"
    )
    constraints: list[Constraint] = Field(
        default_factory=list, description="limits a chosen candidate must meet (metric, window, max, statistic)"
    )

    @model_validator(mode="after")
    def _sampler_fits(self):
        if self.sampler in SINGLE_OBJECTIVE_SAMPLERS and len(self.objectives) != 1:
            raise ValueError(
                f"sampler = {self.sampler!r} optimises one objective; {len(self.objectives)} are "
                "given (use nsga2 or tpe for a Pareto front)"
            )
        labels = [o.label for o in [*self.objectives, *self.monitors, *self.constraints]]
        if len(set(labels)) != len(labels):
            raise ValueError(f"objectives, monitors and constraints need distinct names; got {labels}")
        return self


class TuneSection(TuneOptions):
    """The ``[tune]`` table."""

    name: str = Field("tune", min_length=1, description="the tuning run's name (its Optuna study name)")
    description: str = Field("", description="one line about it")
    base: str = Field(min_length=1, description="a preset name or a scenario file (relative to the tuning file)")
    set: dict[str, Any] = Field(default_factory=dict, description="overrides of the base shared by every run")
    trials: Count = Field(ge=1, le=1_000_000, description="candidates to evaluate in all, 1 to 1,000,000")
    parameters: list[Parameter] = Field(min_length=1, description="the parameters to tune")
    scenarios: list[ScenarioSet] = Field(
        default_factory=list, description="the runs a candidate is scored on (default: the base alone)"
    )

    @model_validator(mode="after")
    def _distinct(self):
        keys = [p.key for p in self.parameters]
        for key in keys:
            if keys.count(key) > 1:
                raise ValueError(f"parameter {key!r} is given twice")
            if key in self.set:
                raise ValueError(f"parameter {key!r} is also in tune.set; tune it or fix it, not both")
        names = [s.name for s in self.scenarios]
        if len(set(names)) != len(names):
            raise ValueError(f"tune.scenarios: names must be distinct, got {names}")
        return self


class TuneFile(Table):
    tune: TuneSection


def read_toml_file(path: str | Path, what: str) -> dict:
    """The mapping of a TOML file, or a one-line :class:`TuningError`."""
    from ..scenarios import ScenarioError
    from ..scenarios.loader import parse_toml, read_text_file

    path = Path(path)
    try:
        if not path.is_file():
            raise TuningError(f"{path}: no such {what} file")
        return parse_toml(read_text_file(path, what), str(path))
    except TuningError:
        raise
    except ScenarioError as exc:
        raise TuningError(str(exc)) from None


def validate(model: type[BaseModel], raw: dict, label: str):
    from ..scenarios.loader import format_validation_errors

    try:
        return model.model_validate(raw)
    except ValidationError as exc:
        raise TuningError(format_validation_errors(label, exc, model)) from None


def read_tune_file(path: str | Path) -> tuple[TuneSection, Path]:
    """Read and validate a tuning file; returns the section and the file's folder."""
    raw = read_toml_file(path, "tuning")
    return validate(TuneFile, raw, str(path)).tune, Path(path).parent


#: the statistics of :func:`statistic` other than the percentiles
_REDUCTIONS: dict[str, Callable[[np.ndarray], Any]] = {
    "mean": np.mean,
    "median": np.median,
    "max": np.max,
    "min": np.min,
    "std": np.std,
}


def statistic(values: np.ndarray, name: str) -> float:
    """``name`` (mean, median, max, min, std, pNN) of ``values``."""
    if name.startswith("p"):
        return float(np.percentile(values, float(name[1:])))
    return float(_REDUCTIONS[name](values))

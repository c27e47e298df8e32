"""The study file: controllers and what each may tune, one budget, a training and a held-out test set.

A study file is TOML with one ``[study]`` table; its search options are those of a tuning file
(:class:`fuzzyftc.tuning.TuneOptions`: sampler, batch, seed, objectives, monitors)::

    [study]
    name = "default"
    base = "paper-case3"                 # a preset or a scenario file (relative to the study file)
    set = { "actuator.limit" = 50.0 }    # shared by every run of every controller
    budget = 2400                        # simulated runs of tuning, the same for every controller
    sampler = "tpe"
    quick = { budget = 48, seeds = 1 }   # --quick: a smaller budget, the first seed of each set

    [[study.objectives]]
    metric = "rmse"                      # what tuning minimises over the training runs

    [[study.controllers]]
    name = "pid"
    set = { "controller.kind" = "pid" }
    parameters = [{ key = "controller.kp", low = 1.0, high = 1000.0, log = true }]

    [[study.train]]                      # scenario sets, as tune.scenarios
    name = "bias-2"
    set = { "faults.0.value" = 2.0 }
    seeds = [1, 2]

    [[study.test]]                       # held out: no run may equal a training run
    name = "bias-5"
    set = { "faults.0.value" = 5.0 }
    seeds = [11, 12]
    family = "bias"                      # the figures' panels: one per family
    magnitude = 5.0                      # the figures' x axis

Every controller is tuned for ``budget // (training runs)`` trials, so each receives exactly the
same number of simulated runs; each is then evaluated once on every test run.
"""

from __future__ import annotations

import re
from typing import Any

from pydantic import Field, field_validator, model_validator

from ..config_types import Count, Real
from ..tuning.spec import Constraint, Parameter, ScenarioSet, Table, TuneOptions, read_toml_file, validate

#: what a controller entry may set or tune: the controller and its design (fuzzy sets, filter);
#: anything else (the plant, faults, seeds, the simulation) is the world every controller shares
CONTROLLER_KEYS = ("controller", "fuzzy", "filter")
#: a controller's name is a file name in the study's folder: an identifier, never a path
NAME = re.compile(r"^[A-Za-z0-9_][A-Za-z0-9_+-]*(\.[A-Za-z0-9_+-]+)*$")
MAX_NAME = 64


def is_controller_key(key: str) -> bool:
    """Whether a dotted scenario key belongs to the controller (:data:`CONTROLLER_KEYS`)."""
    return key.split(".", 1)[0] in CONTROLLER_KEYS


class ControllerEntry(Table):
    """One ``[[study.controllers]]`` entry: a name, its overrides, its tuned parameters."""

    name: str = Field(min_length=1, description="its name in tables, figures and file names (an identifier)")
    set: dict[str, Any] = Field(
        default_factory=dict, description="overrides that make this controller (controller.kind and fixed values)"
    )
    parameters: list[Parameter] = Field(min_length=1, description="the parameters tuning may change")

    @field_validator("name")
    @classmethod
    def _identifier(cls, name: str) -> str:
        if len(name) > MAX_NAME or not NAME.fullmatch(name):
            raise ValueError(
                f"name = {name!r}: a controller's name names its files (best/NAME.toml): letters, digits, "
                f"'_', '+', '-' and inner dots, at most {MAX_NAME} characters; no '/', '..' or control characters"
            )
        return name

    @model_validator(mode="after")
    def _distinct(self):
        keys = [p.key for p in self.parameters]
        for key in [*keys, *self.set]:
            if not is_controller_key(key):
                raise ValueError(
                    f"{self.name}: key {key!r} is not the controller's: a controller may set or tune keys under "
                    f"{', '.join(k + '.' for k in CONTROLLER_KEYS)} only; the world (plant, faults, seeds, sim) "
                    "is the study's, the same for every controller"
                )
        for key in keys:
            if keys.count(key) > 1:
                raise ValueError(f"{self.name}: parameter {key!r} is given twice")
            if key in self.set:
                raise ValueError(f"{self.name}: parameter {key!r} is also in set; tune it or fix it, not both")
        return self


class WorldSet(ScenarioSet):
    """A training or test set: overrides of the world (plant, faults, noise, simulation), never
    of the controller, which is each controller entry's."""

    @model_validator(mode="after")
    def _world_only(self):
        for key in self.set:
            if is_controller_key(key):
                raise ValueError(
                    f"{self.name}: key {key!r} belongs to the controllers; a training or test set changes the "
                    "world (plant, faults, noise, sim, metrics), the same for every controller"
                )
        return self


class TestSet(WorldSet):
    """One ``[[study.test]]`` entry: a scenario set with its family and fault magnitude."""

    family: str = Field("test", min_length=1, description="what it varies (bias, noise, ...): one figure panel each")
    magnitude: Real | None = Field(None, description="the fault magnitude (the figures' x axis)")


class Quick(Table):
    """``quick``: what ``--quick`` changes, for a run of a minute."""

    budget: Count = Field(ge=1, description="the tuning budget of a quick run")
    seeds: Count | None = Field(None, ge=1, description="keep the first N seeds of every set")
    test: Count | None = Field(None, ge=1, description="keep the first N test sets")
    tuning_seeds: Count | None = Field(None, ge=1, le=100, description="tuning seeds of a quick run")
    pareto_points: Count | None = Field(None, ge=0, le=100, description="test-set Pareto candidates of a quick run")


class StudySection(TuneOptions):
    """The ``[study]`` table."""

    name: str = Field("study", min_length=1, description="the study's name")
    description: str = Field("", description="one line about it")
    base: str = Field(min_length=1, description="a preset name or a scenario file (relative to the study file)")
    set: dict[str, Any] = Field(default_factory=dict, description="overrides shared by every run")
    budget: Count = Field(ge=1, le=10_000_000, description="simulated runs of tuning per controller and tuning seed")
    tuning_seeds: Count = Field(
        3, ge=1, le=100, description="each controller is tuned once per sampler seed seed, seed + 1, ... (the spread)"
    )
    settling_time: float | None = Field(
        None, gt=0, description="end of the transient window [s] of every run (metrics.settling_time)"
    )
    limits: list[Constraint] | None = Field(
        None,
        description="what a deployable controller meets on the test runs (default: the tuning constraints)",
    )
    pareto_points: Count = Field(
        6, ge=0, le=100, description="feasible Pareto-front trials per controller also run on the test set"
    )
    controllers: list[ControllerEntry] = Field(min_length=1, description="the controllers compared")
    train: list[WorldSet] = Field(min_length=1, description="the training scenario sets")
    test: list[TestSet] = Field(min_length=1, description="the held-out test scenario sets")
    trajectory: str | None = Field(
        None, description="the test set whose first seed's trajectories the report draws (default: the middle one)"
    )
    quick: Quick | None = Field(None, description="what --quick changes: budget, seeds, test")

    @model_validator(mode="after")
    def _names(self):
        if self.seed + self.tuning_seeds - 1 > 2**32 - 1:
            raise ValueError(f"seed = {self.seed} with tuning_seeds = {self.tuning_seeds}: the seeds pass 2^32 - 1")
        for what, items in (("controllers", self.controllers), ("train", self.train), ("test", self.test)):
            names = [c.name for c in items]
            if len(set(names)) != len(names):
                raise ValueError(f"study.{what}: names must be distinct, got {names}")
        if self.trajectory is not None and self.trajectory not in [t.name for t in self.test]:
            raise ValueError(
                f"trajectory = {self.trajectory!r}: not a test set; test sets: {', '.join(t.name for t in self.test)}"
            )
        return self

    def quickened(self) -> StudySection:
        """The study as ``--quick`` runs it (the quick budget, fewer seeds and test sets)."""
        if self.quick is None:
            return self
        cut = lambda sets: [
            s.model_copy(update={"seeds": s.seeds[: self.quick.seeds]}) if s.seeds and self.quick.seeds else s
            for s in sets
        ]
        test = cut(self.test)[: self.quick.test] if self.quick.test else cut(self.test)
        trajectory = self.trajectory if self.trajectory in [t.name for t in test] else None
        update = {"budget": self.quick.budget, "train": cut(self.train), "test": test, "trajectory": trajectory}
        if self.quick.tuning_seeds is not None:
            update["tuning_seeds"] = self.quick.tuning_seeds
        if self.quick.pareto_points is not None:
            update["pareto_points"] = self.quick.pareto_points
        return self.model_copy(update=update)

    @property
    def sampler_seeds(self) -> list[int]:
        """The tuning (sampler) seeds: ``seed``, ``seed + 1``, ... (``tuning_seeds`` of them)."""
        return [self.seed + j for j in range(self.tuning_seeds)]

    @property
    def deployment_limits(self) -> list[Constraint]:
        """What a deployable controller meets on the test runs: ``limits``, or the constraints."""
        return list(self.constraints if self.limits is None else self.limits)


class StudyFile(Table):
    study: StudySection


def read_study_file(path) -> StudySection:
    """Read and validate a study file (a one-line :class:`~fuzzyftc.tuning.TuningError` per problem)."""
    return validate(StudyFile, read_toml_file(path, "study"), str(path)).study

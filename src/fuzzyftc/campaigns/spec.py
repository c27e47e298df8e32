"""The campaign file: a base scenario, a grid of values, random draws, replications and a seed.

A campaign file is TOML with one ``[campaign]`` table::

    [campaign]
    base = "paper-case3"        # a preset, or a scenario file (relative to the campaign file)
    seed = 2026                 # the seed of every run's own stream (see plan.py)
    replications = 10           # runs per grid point
    chunk = 64                  # runs per task and per Parquet part (optional)
    set = { "sim.T" = 10.0 }    # overrides of the base that every run shares (optional)

    [[campaign.grid]]           # the cross product of all grid axes
    key = "faults.0.value"
    values = [0.5, 1.0, 2.0]    # or start/stop/num with scale = "linear" or "log"

    [[campaign.random]]         # drawn per run from the run's own stream
    key = "faults.1.start"
    distribution = "uniform"    # uniform, normal, loguniform, choice
    low = 2.0
    high = 8.0

Keys are the dotted keys of ``fuzzyftc run --set`` (``faults.00.value`` is read as
``faults.0.value``); a grid value may be a whole table (a ``controller`` with its parameters).
Validated once at the boundary (pydantic), with messages that name the key, the value and what is
allowed: numbers and counts of their own type (``chunk = 2.5`` and ``replications = "3"`` are
refused), no key twice or inside another's table, draws whose arithmetic stays finite, and at
most :func:`fuzzyftc.limits.max_campaign_runs` runs, counted from the axes' lengths before any
value is built. The values are then checked against the scenario itself
(:func:`fuzzyftc.campaigns.plan.CampaignPlan.check`).
"""

from __future__ import annotations

import hashlib
import json
import math
from pathlib import Path
from typing import Any, ClassVar, Literal, get_args

import numpy as np
from pydantic import BaseModel, ConfigDict, Field, ValidationError, field_validator, model_validator

from ..config_types import Count, Real
from ..limits import MAX_AXIS_VALUES, max_campaign_runs
from ..scenarios.loader import ScenarioError, format_validation_errors, normalise_key, parse_toml, read_text_file

Distribution = Literal["uniform", "normal", "loguniform", "choice"]
DISTRIBUTIONS = get_args(Distribution)


class CampaignError(ScenarioError):
    """A campaign that cannot be read, planned or continued; the message names the key (a
    :class:`~fuzzyftc.ScenarioError`, so a ``ValueError``: the one boundary for input)."""


def digest(value) -> str:
    """SHA-256 of a JSON-able value (sorted keys): what identifies a campaign or a tuning problem."""
    return hashlib.sha256(json.dumps(value, sort_keys=True, default=str).encode()).hexdigest()


class _Table(BaseModel):
    model_config = ConfigDict(extra="forbid", allow_inf_nan=False, frozen=True)


def _scalar_kind(values: list) -> str:
    """The column type of a list of axis values: int, float, str, bool or label (anything else)."""
    if all(isinstance(v, bool) for v in values):
        return "bool"
    if all(isinstance(v, int) and not isinstance(v, bool) for v in values):
        return "int"
    if all(isinstance(v, (int, float)) and not isinstance(v, bool) for v in values):
        return "float"
    if all(isinstance(v, str) for v in values):
        return "str"
    return "label"


def _label(value) -> str:
    """A short text for a table or list value: ``kind=pid, kp=50.0``."""
    if isinstance(value, dict):
        return ", ".join(f"{k}={_label(v)}" for k, v in value.items())
    if isinstance(value, list):
        return "[" + ", ".join(_label(v) for v in value) + "]"
    return str(value)


class GridAxis(_Table):
    """One ``[[campaign.grid]]`` axis: explicit ``values``, or ``num`` points from ``start`` to
    ``stop`` spaced linearly or logarithmically; ``labels`` name the values in the results."""

    key: str = Field(min_length=1, description="a dotted scenario key (faults.0.value, controller, ...)")
    values: list[Any] | None = Field(None, description="the values, numbers, strings or tables")
    start: Real | None = Field(None, description="first value of a spaced axis")
    stop: Real | None = Field(None, description="last value of a spaced axis")
    num: Count | None = Field(None, description=f"number of values of a spaced axis, 1 to {MAX_AXIS_VALUES:,}")
    scale: Literal["linear", "log"] = Field("linear", description="spacing of start/stop/num")
    labels: list[str] | None = Field(None, description="the values' names in the results (one per value)")

    _normalised_key = field_validator("key")(normalise_key)

    @model_validator(mode="after")
    def _one_way(self):
        spaced = (self.start, self.stop, self.num)
        if self.values is not None:
            if any(v is not None for v in spaced):
                raise ValueError(f"{self.key}: give 'values' or 'start', 'stop' and 'num', not both")
            if not self.values:
                raise ValueError(f"{self.key}: 'values' is empty; give at least one value")
        elif self.start is None or self.stop is None or self.num is None:
            raise ValueError(f"{self.key}: give 'values', or all of 'start', 'stop' and 'num'")
        else:
            if self.num < 1:
                raise ValueError(f"{self.key}: num = {self.num}: must be >= 1")
            if self.scale == "log" and not (self.start > 0 and self.stop > 0):
                raise ValueError(
                    f"{self.key}: scale = 'log' needs start > 0 and stop > 0, got {self.start} and {self.stop}"
                )
            if not math.isfinite(self.stop - self.start):
                raise ValueError(
                    f"{self.key}: stop - start = {self.stop:g} - ({self.start:g}) overflows; the values "
                    "between them cannot be spaced"
                )
        if self.count() > MAX_AXIS_VALUES:  # counted, not built: a num of 1e12 allocates nothing
            what = f"num = {self.count():,}" if self.values is None else f"{self.count():,} values"
            raise ValueError(
                f"{self.key}: {what}: a grid axis has at most {MAX_AXIS_VALUES:,} values (each is checked "
                "against the scenario before any run); draw the key with a [[campaign.random]] axis instead"
            )
        if self.labels is not None and len(self.labels) != self.count():
            raise ValueError(f"{self.key}: {len(self.labels)} labels for {self.count()} values")
        seen: set = set()
        for value in self.column_values():  # one label per value: the rows must say which run is which
            if value in seen:
                given = "labels: the label" if self.labels is not None else "the value"
                raise ValueError(
                    f"{self.key}: {given} {value!r} is given twice; the results would not tell their runs apart"
                )
            seen.add(value)
        return self

    def count(self) -> int:
        """The number of values, without building them."""
        if self.values is not None:
            return len(self.values)
        return self.num or 0

    def points(self) -> list:
        """The axis values, in order."""
        if self.values is not None:
            return list(self.values)
        start, stop, num = self.start, self.stop, self.num
        if start is None or stop is None or num is None:  # the validator requires all three without values
            raise CampaignError(f"{self.key}: give 'values', or all of 'start', 'stop' and 'num'")
        space = np.geomspace if self.scale == "log" else np.linspace
        return space(start, stop, num).tolist()

    def column_values(self) -> list:
        """What the results column holds for each value: the value, or its label."""
        points = self.points()
        if self.labels is not None:
            return list(self.labels)
        kind = _scalar_kind(points)
        if kind == "label":
            return [_label(v) for v in points]
        return [float(v) for v in points] if kind == "float" else points


class RandomAxis(_Table):
    """One ``[[campaign.random]]`` axis, drawn per run from the run's own stream.

    ``uniform`` on ``[low, high)``; ``loguniform``: ``exp`` of a uniform on ``[log low, log high)``;
    ``normal`` with ``mean`` and ``std``, optionally clipped to ``[low, high]``; ``choice`` of
    ``values`` with optional ``weights``.
    """

    key: str = Field(min_length=1, description="a dotted scenario key")
    distribution: Distribution = Field(description="uniform, normal, loguniform or choice")
    low: Real | None = Field(None, description="lower bound (uniform, loguniform; normal: clip)")
    high: Real | None = Field(None, description="upper bound (uniform, loguniform; normal: clip)")
    mean: Real | None = Field(None, description="normal: the mean")
    std: Real | None = Field(None, description="normal: the standard deviation, > 0")
    values: list[Any] | None = Field(None, description="choice: the values")
    weights: list[Real] | None = Field(None, description="choice: their probabilities (normalised)")

    _normalised_key = field_validator("key")(normalise_key)

    _FIELDS: ClassVar[dict[str, tuple[set, set]]] = {  # (allowed, required) parameters
        "uniform": ({"low", "high"}, {"low", "high"}),
        "loguniform": ({"low", "high"}, {"low", "high"}),
        "normal": ({"mean", "std", "low", "high"}, {"mean", "std"}),
        "choice": ({"values", "weights"}, {"values"}),
    }

    @model_validator(mode="after")
    def _fields_of_distribution(self):
        allowed, required = self._FIELDS[self.distribution]
        for name in ("low", "high", "mean", "std", "values", "weights"):
            if getattr(self, name) is not None and name not in allowed:
                raise ValueError(
                    f"{self.key}: '{name}' is not a parameter of a {self.distribution} draw "
                    f"(its parameters: {', '.join(sorted(allowed))})"
                )
        for name in sorted(required):
            if getattr(self, name) is None:
                raise ValueError(f"{self.key}: a {self.distribution} draw needs '{name}'")
        if self.low is not None and self.high is not None and not self.low < self.high:
            raise ValueError(f"{self.key}: low = {self.low} must be < high = {self.high}")
        if self.distribution == "loguniform" and not self.low > 0:
            raise ValueError(f"{self.key}: a loguniform draw needs low > 0, got {self.low}")
        if self.distribution == "uniform" and not math.isfinite(self.high - self.low):
            raise ValueError(
                f"{self.key}: high - low = {self.high:g} - ({self.low:g}) overflows; a uniform draw "
                "needs a range of finite width"
            )
        if self.distribution == "normal":
            if not self.std > 0:
                raise ValueError(f"{self.key}: std = {self.std}: must be > 0")
            if not math.isfinite(abs(self.mean) + _NORMAL_REACH * self.std):  # mean + std * z, |z| < 64
                raise ValueError(f"{self.key}: mean = {self.mean:g}, std = {self.std:g}: draws would overflow")
        if self.distribution == "choice":
            if not self.values:
                raise ValueError(f"{self.key}: 'values' is empty; give at least one value")
            if self.weights is not None:
                if len(self.weights) != len(self.values):
                    raise ValueError(f"{self.key}: {len(self.weights)} weights for {len(self.values)} values")
                total = _total(self.weights)
                if any(w < 0 for w in self.weights) or not total > 0:
                    raise ValueError(f"{self.key}: weights = {self.weights}: must be >= 0 with a positive sum")
                # numpy's own test of the probabilities a choice is drawn with
                if not (math.isfinite(total) and abs(float(self.probabilities().sum()) - 1.0) <= _P_TOLERANCE):
                    raise ValueError(
                        f"{self.key}: weights = {self.weights}: their sum ({total:g}) overflows; "
                        "give smaller numbers in the same ratio"
                    )
            if _scalar_kind(self.values) == "label":
                raise ValueError(f"{self.key}: choice values must be numbers, strings or booleans of one type")
        return self

    def probabilities(self) -> np.ndarray | None:
        """A choice's weights normalised to sum to 1 (None: equal)."""
        return None if self.weights is None else np.asarray(self.weights) / _total(self.weights)

    def bounds(self) -> tuple[float, float]:
        """``(low, high)`` of a uniform or loguniform draw (its validator requires both)."""
        if self.low is None or self.high is None:
            raise CampaignError(f"{self.key}: a {self.distribution} draw needs 'low' and 'high'")
        return self.low, self.high

    def mean_std(self) -> tuple[float, float]:
        """``(mean, std)`` of a normal draw (its validator requires both)."""
        if self.mean is None or self.std is None:
            raise CampaignError(f"{self.key}: a {self.distribution} draw needs 'mean' and 'std'")
        return self.mean, self.std

    def choices(self) -> list[Any]:
        """The ``values`` of a choice draw (its validator requires them)."""
        if self.values is None:
            raise CampaignError(f"{self.key}: a {self.distribution} draw needs 'values'")
        return self.values

    def draw(self, rng: np.random.Generator):
        """One value from ``rng`` (a plain Python number or string)."""
        if self.distribution == "uniform":
            low, high = self.bounds()
            return float(rng.uniform(low, high))
        if self.distribution == "loguniform":
            low, high = self.bounds()
            return float(math.exp(rng.uniform(math.log(low), math.log(high))))
        if self.distribution == "normal":
            mean, std = self.mean_std()
            value = float(rng.normal(mean, std))
            return min(
                max(value, -math.inf if self.low is None else self.low), math.inf if self.high is None else self.high
            )
        values = self.choices()
        value = values[int(rng.choice(len(values), p=self.probabilities()))]
        return self._drawn(value)

    def _drawn(self, value):
        """A choice value as a draw returns it (an int among floats as a float)."""
        return float(value) if _scalar_kind(self.choices()) == "float" else value

    def representative(self):
        """A value a draw can take (the middle of its range), at which the other axes are checked."""
        return self.checked_values()[0][1]

    def checked_values(self) -> list[tuple[str, Any]]:
        """``(what, value)`` for the values checked against the scenario before any run: the
        middle and both ends of a uniform or loguniform range, a normal draw's mean and its clip
        bounds, every value of a choice. (A normal draw without bounds can still fall where its
        run is invalid: that run is a row with its error.)"""
        if self.distribution == "choice":
            return [(f"value {j} of the choice", self._drawn(v)) for j, v in enumerate(self.choices())]
        if self.distribution == "normal":
            mean, _ = self.mean_std()
            clipped = min(
                max(mean, -math.inf if self.low is None else self.low), math.inf if self.high is None else self.high
            )
            ends = [("its clip at low", self.low), ("its clip at high", self.high)]
            return [("its mean", clipped)] + [(what, v) for what, v in ends if v is not None]
        low, high = self.bounds()
        middle = math.sqrt(low) * math.sqrt(high) if self.distribution == "loguniform" else low + 0.5 * (high - low)
        return [
            ("the middle of its range", middle),
            ("the low end of its range", low),
            ("the high end of its range", high),
        ]


_NORMAL_REACH = 64.0  # beyond any standard normal numpy draws: a draw is mean + std * z
_P_TOLERANCE = math.sqrt(np.finfo(np.float64).eps)  # numpy's tolerance on the sum of choice probabilities


def _total(weights: list[float]) -> float:
    """The exact sum of ``weights`` (``inf`` if it overflows)."""
    try:
        return math.fsum(weights)
    except OverflowError:
        return math.inf


def _prefix(a: str, b: str) -> bool:
    """``a`` names a table that holds ``b`` (``controller`` holds ``controller.kind``)."""
    return b.startswith(a + ".")


#: keys that start a fresh section when set to another value (fuzzyftc.scenarios.loader.apply_overrides)
_FRESH_SECTION = ("controller.kind", "plant.name")


class CampaignSection(_Table):
    """The ``[campaign]`` table."""

    name: str = Field("campaign", description="the campaign's name")
    description: str = Field("", description="one line about it")
    base: str = Field(min_length=1, description="a preset name or a scenario file (relative to the campaign file)")
    seed: Count = Field(0, ge=0, description="seed of the runs' streams, >= 0")
    replications: Count = Field(1, ge=1, description="runs per grid point, each with its own seed, >= 1")
    chunk: Count = Field(64, ge=1, description="runs per task and per Parquet part, >= 1")
    set: dict[str, Any] = Field(default_factory=dict, description="overrides of the base shared by every run")
    grid: list[GridAxis] = Field(default_factory=list, description="grid axes (their cross product)")
    random: list[RandomAxis] = Field(default_factory=list, description="axes drawn per run")
    metric: str | None = Field(
        None,
        description="the metric that ranks the worst runs and fills the heat maps; "
        "default: the first output's rmse_after_fault (rmse without faults)",
    )

    @field_validator("set")
    @classmethod
    def _normalised_set(cls, value: dict[str, Any]) -> dict[str, Any]:
        out: dict[str, Any] = {}
        for key, item in value.items():
            if normalise_key(key) in out:
                raise ValueError(f"{key!r} and {normalise_key(key)!r} are one key, given twice")
            out[normalise_key(key)] = item
        return out

    @model_validator(mode="after")
    def _distinct_keys(self):
        seen: dict[str, str] = {}
        keys = (
            [("grid", a.key) for a in self.grid]
            + [("random", a.key) for a in self.random]
            + [("set", k) for k in self.set]
        )
        for where, key in keys:
            if key == "seed":
                raise ValueError(
                    f"campaign.{where}: key 'seed' is not allowed: every run's seed is derived "
                    "from campaign.seed and the run's index"
                )
            if key in seen:
                raise ValueError(f"key {key!r} is given twice (in campaign.{seen[key]} and campaign.{where})")
            seen[key] = where
        # a key inside another's table: one would override the other, and the results would label
        # values the runs did not use (only a shared table refined by an axis is meant)
        for where, key in keys:
            for other_where, other in keys:
                if _prefix(key, other) and not (where == "set" and other_where != "set"):
                    raise ValueError(
                        f"campaign.{where} {key!r} and campaign.{other_where} {other!r} overlap: {key!r} holds "
                        f"{other!r}; give one of them (a table value can hold both)"
                    )
                section = key.split(".")[0]
                if where != "set" and key in _FRESH_SECTION and other_where == "set" and _prefix(section, other):
                    raise ValueError(
                        f"campaign.set {other!r} would be lost in runs of the axis {key!r}: setting {key} starts "
                        f"a fresh [{section}] section; give the axis table values that hold it instead"
                    )
        return self

    @model_validator(mode="after")
    def _runs_within_the_cap(self):
        """Count the runs from the axes' lengths (nothing is built) and refuse more than the cap."""
        cap = max_campaign_runs()
        raise_it = f"above the cap of {cap:,} runs per campaign (set FUZZYFTC_MAX_RUNS to raise it)"
        points = 1
        for j, axis in enumerate(self.grid):
            points *= axis.count()
            if points > cap:
                sizes = " x ".join(f"{a.count():,}" for a in self.grid[: j + 1])
                raise ValueError(f"campaign.grid: {sizes} = {points:,} grid points, {raise_it}")
        runs = points * self.replications
        if runs > cap:
            per = f" x {points:,} grid points = {runs:,} runs" if points > 1 else " runs"
            raise ValueError(f"campaign.replications = {self.replications:,}{per}, {raise_it}")
        return self


class CampaignFile(_Table):
    campaign: CampaignSection


def parse_campaign(raw: dict, label: str = "campaign") -> CampaignSection:
    """Validate a campaign given as a mapping (as read from TOML)."""
    try:
        return CampaignFile.model_validate(raw).campaign
    except ValidationError as exc:
        raise CampaignError(format_validation_errors(label, exc, CampaignFile)) from None


def read_campaign(path: str | Path) -> tuple[CampaignSection, Path]:
    """Read and validate a campaign file; returns the section and the file's folder."""
    path = Path(path)
    if not path.is_file():
        raise CampaignError(f"{path}: no such campaign file")
    try:  # the scenarios' reading: encoding, syntax and nesting refused in one line
        raw = parse_toml(read_text_file(path, "campaign"), str(path))
    except CampaignError:
        raise
    except ScenarioError as exc:
        raise CampaignError(str(exc)) from None
    return parse_campaign(raw, str(path)), path.parent

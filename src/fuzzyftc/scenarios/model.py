"""The scenario schema: every key a scenario file may have, its type, default and allowed values.

Validated once, at the boundary (pydantic, unknown keys refused). After validation a
:class:`Scenario` is *resolved*: every default that depends on the plant (initial state, fuzzy
inputs, the fault time used by the metrics) is filled in, so that dumping it gives a file that
reruns to the identical result. Code past this point trusts it.
"""

from __future__ import annotations

import functools
import math
from typing import Any, Literal

import numpy as np
from pydantic import ConfigDict, Field, create_model, field_validator, model_validator

from ..config_types import (NonNegative, NumberOrExpression, Positive, PositiveOrList, Real, RealOrList, Section,
                            real)
from ..controllers import DEFAULT_KIND, ControllerConfig, controller_kinds, get_controller
from ..faults import actuator as actuator_faults
from ..faults import sensor as sensor_faults
from ..faults.expressions import ExpressionError, compile_expression
from ..filters.butterworth import ORDERS
from ..plants import get_plant, plant_names
from ..references import KINDS as REFERENCE_KINDS
from ..simulation.structures import MODES

class PlantConfig(Section):
    """``[plant]``: which plant, its parameters and initial state."""

    name: str = "two-pendulums"
    params: dict[str, Any] = Field(default_factory=dict)
    x0: list[NumberOrExpression] | None = None


class ReferenceConfig(Section):
    """``[reference]``: one signal per output; a number applies to every output (eq. 39)."""

    kind: Literal[REFERENCE_KINDS] | list[Literal[REFERENCE_KINDS]] = "sine"
    amplitude: RealOrList = 1.0
    frequency: RealOrList = 1.0
    phase: RealOrList = 0.0
    offset: RealOrList = 0.0


class FuzzyConfig(Section):
    """``[fuzzy]``: the fuzzy basis of every subsystem (A4).

    ``centers`` is one list for every input or a list of lists, one per state input; ``widths`` a
    number, a list matching ``centers`` or a list of lists. ``inputs = "state+filtered"`` appends
    the subsystem's filtered control with ``filtered_centers`` / ``filtered_widths``.
    """

    inputs: Literal["state", "state+filtered"] = "state"
    states: list[str] | None = None
    centers: list[Any] = Field(default_factory=lambda: [-3.5, -1.5, 0.0, 1.5, 3.5])
    widths: Any = 1.6
    filtered_centers: list[Real] = Field(default_factory=lambda: [-6.0, -3.0, 0.0, 3.0, 6.0])
    filtered_widths: Any = 2.5


class FilterConfig(Section):
    """``[filter]``: Butterworth low-pass ``H_L(s)`` (Fig. 1, Table 2, eq. 40; A5)."""

    order: int = 2
    cutoff: Positive = 1.0

    @model_validator(mode="after")
    def _order(self):
        if self.order not in ORDERS:
            raise ValueError(f"filter.order = {self.order}: allowed orders are {', '.join(map(str, ORDERS))}")
        return self


def controller_section(value) -> ControllerConfig:
    """The ``[controller]`` section of the kind it names (``daffttc`` when it names none)."""
    if isinstance(value, ControllerConfig):
        return value
    if value is None:
        value = {}
    if not isinstance(value, dict):
        raise ValueError(f"expected a table with a 'kind' (one of {', '.join(controller_kinds())}), got {value!r}")
    kind = value.get("kind", DEFAULT_KIND)
    if not isinstance(kind, str) or kind not in controller_kinds():
        # a pydantic error at controller.kind listing the kinds (a registry, so built here)
        create_model("ControllerKind", __config__=ConfigDict(extra="ignore"),
                     kind=(Literal[tuple(controller_kinds())], ...)).model_validate(value)
    return get_controller(kind).Config.model_validate({**value, "kind": kind})


class ActuatorConfig(Section):
    """``[actuator]``: the range of the actuators. ``limit`` (one number, or one per input)
    saturates the controller's command to ``[-limit, limit]`` before the faults act; every
    controller sees the same limit. None: no limit."""

    limit: PositiveOrList | None = None


class DisturbanceConfig(Section):
    """``[disturbance]``: process disturbance ``d_i(t)`` in the highest-derivative channel (A6)."""

    kind: Literal["gaussian", "none"] = "gaussian"
    mean: RealOrList = 0.0
    variance: RealOrList = 1.2
    clip: Positive | None = None


class MeasurementNoiseConfig(Section):
    """``[measurement_noise]``: Gaussian noise on every measured state (the other reading of A6)."""

    mean: RealOrList = 0.0
    variance: RealOrList = 0.0
    clip: Positive | None = None


class ActuatorFaultConfig(Section):
    """One ``[[faults]]`` table: an actuator fault of Table 1 (see :mod:`fuzzyftc.faults.actuator`)."""

    kind: Literal[actuator_faults.KINDS] = "generic"
    target: str
    start: NonNegative
    end: Positive | None = None
    value: Real | None = None
    rate: Real | None = None
    origin: Literal["absolute", "onset"] = "absolute"
    rho: NumberOrExpression | None = None
    ubar: NumberOrExpression | None = None

    _FIELDS = {
        "generic": ({"rho", "ubar"}, set()),
        "bias": ({"value"}, {"value"}),
        "lock_in_place": ({"value"}, {"value"}),  # Table 1: "Lock in place, also called Bias"
        "drift": ({"rate", "origin"}, {"rate"}),
        "loss_of_accuracy": ({"ubar"}, {"ubar"}),
        "loss_of_effectiveness": ({"rho"}, {"rho"}),
        "total_loss": (set(), set()),
        "stuck": (set(), set()),
    }

    @model_validator(mode="after")
    def _fields_of_kind(self):
        allowed, required = self._FIELDS[self.kind]
        for key in ("value", "rate", "rho", "ubar"):
            if getattr(self, key) is not None and key not in allowed:
                raise ValueError(f"{key} is not a field of a {self.kind!r} fault (its fields: "
                                 f"{', '.join(sorted(allowed)) or 'none beyond target, start, end'})")
        for key in required:
            if getattr(self, key) is None:
                raise ValueError(f"a {self.kind!r} fault needs {key!r}")
        if self.kind == "generic" and self.rho is None and self.ubar is None:
            raise ValueError("a generic fault needs 'rho', 'ubar' or both")
        if self.end is not None and self.end <= self.start:
            raise ValueError(f"end = {self.end} must be after start = {self.start}")
        if self.kind == "loss_of_effectiveness" and not isinstance(self.rho, str) and not 0 <= self.rho <= 1:
            raise ValueError(f"rho = {self.rho}: a loss of effectiveness keeps a fraction in [0, 1] "
                             "(use kind = 'generic' for any other gain)")
        return self


class SensorFaultConfig(Section):
    """One ``[[sensor_faults]]`` table (see :mod:`fuzzyftc.faults.sensor`; A10)."""

    kind: Literal[sensor_faults.KINDS]
    target: str
    start: NonNegative
    end: Positive | None = None
    value: Real = 0.0

    @model_validator(mode="after")
    def _window(self):
        if self.end is not None and self.end <= self.start:
            raise ValueError(f"end = {self.end} must be after start = {self.start}")
        if self.kind == "noise" and self.value < 0:
            raise ValueError(f"value = {self.value}: the standard deviation of sensor noise must be >= 0")
        return self


class SimConfig(Section):
    """``[sim]``: horizon, step and discretisation of the loop (A11, A12)."""

    T: Positive = 20.0
    dt: Positive = 0.01
    mode: Literal[MODES] = "continuous"
    substeps: int = 1
    divergence_bound: Positive = 1e3

    @model_validator(mode="after")
    def _grid(self):
        steps = self.T / self.dt
        if abs(steps - round(steps)) > 1e-9 * max(1.0, steps):
            raise ValueError(f"sim.T = {self.T} is not a multiple of sim.dt = {self.dt}")
        if self.substeps < 1:
            raise ValueError(f"sim.substeps = {self.substeps}: must be an integer >= 1")
        return self

    @property
    def steps(self) -> int:
        return int(round(self.T / self.dt))


class MetricsConfig(Section):
    """``[metrics]``: the recovery band and the fault time that splits the windows (SPEC 4)."""

    band: Positive = 0.05
    fault_time: NonNegative | None = None


class Scenario(Section):
    """A whole scenario: plant, reference, controller, faults, simulation and metrics settings."""

    name: str = "custom"
    description: str = ""
    seed: int = 0
    plant: PlantConfig = Field(default_factory=PlantConfig)
    reference: ReferenceConfig = Field(default_factory=ReferenceConfig)
    fuzzy: FuzzyConfig = Field(default_factory=FuzzyConfig)
    filter: FilterConfig = Field(default_factory=FilterConfig)
    controller: Any = Field(default_factory=lambda: controller_section({}))
    actuator: ActuatorConfig = Field(default_factory=ActuatorConfig)
    disturbance: DisturbanceConfig = Field(default_factory=DisturbanceConfig)
    measurement_noise: MeasurementNoiseConfig = Field(default_factory=MeasurementNoiseConfig)
    faults: list[ActuatorFaultConfig] = Field(default_factory=list)
    sensor_faults: list[SensorFaultConfig] = Field(default_factory=list)
    sim: SimConfig = Field(default_factory=SimConfig)
    metrics: MetricsConfig = Field(default_factory=MetricsConfig)

    @field_validator("controller", mode="before")
    @classmethod
    def _controller_kind(cls, value):
        return controller_section(value)

    @model_validator(mode="after")
    def _resolve_against_plant(self):
        """Checks that need the plant, then fill its defaults in (messages name the key)."""
        if self.seed < 0:
            raise ValueError(f"seed = {self.seed}: must be an integer >= 0")
        try:
            plant = get_plant(self.plant.name)
        except KeyError:
            raise ValueError(f"plant.name = {self.plant.name!r}: unknown plant; known: {', '.join(plant_names())}") from None
        self._check_plant_params(plant)
        names = {"t": 0, **{s: 1 + j for j, s in enumerate(plant.state_names)}}
        constants_only = {}
        if self.plant.x0 is None:
            self.plant.x0 = list(plant.x0)
        if len(self.plant.x0) != plant.n_states:
            raise ValueError(f"plant.x0 has {len(self.plant.x0)} entries; {plant.name} has "
                             f"{plant.n_states} states ({', '.join(plant.state_names)})")
        for j, v in enumerate(self.plant.x0):
            value = _compile(f"plant.x0[{j}]", v, constants_only)(np.zeros(1))
            if not abs(value) <= self.sim.divergence_bound:
                raise ValueError(f"plant.x0[{j}] = {v!r} = {value:g}: beyond sim.divergence_bound = "
                                 f"{self.sim.divergence_bound:g}")
        for key in ("kind", "amplitude", "frequency", "phase", "offset"):
            _per_item(f"reference.{key}", getattr(self.reference, key), plant.q, "outputs")
        self._check_fuzzy(plant)
        self.controller = get_controller(self.controller.kind).resolve(self.controller, plant)
        if self.actuator.limit is not None:
            _per_item("actuator.limit", self.actuator.limit, plant.q, "inputs")
        for key in ("mean", "variance"):
            _per_item(f"disturbance.{key}", getattr(self.disturbance, key), plant.q, "subsystems")
            _per_item(f"measurement_noise.{key}", getattr(self.measurement_noise, key), plant.n_states, "states")
        for key, section in (("disturbance", self.disturbance), ("measurement_noise", self.measurement_noise)):
            if np.any(np.asarray(section.variance) < 0):
                raise ValueError(f"{key}.variance = {section.variance}: must be >= 0")
        variables = {**names, **{u: 1 + plant.n_states + i for i, u in enumerate(plant.input_names)}}
        indexed = {"x": (1, plant.n_states), "u": (1 + plant.n_states, plant.q)}
        for f, fault in enumerate(self.faults):
            if fault.target != "all" and fault.target not in plant.input_names:
                raise ValueError(f"faults[{f}].target = {fault.target!r}: not an actuator of {plant.name}; "
                                 f"allowed: all, {', '.join(plant.input_names)}")
            for key in ("rho", "ubar"):
                value = getattr(fault, key)
                if value is not None:
                    _compile(f"faults[{f}].{key}", value, variables, indexed)
        for f, fault in enumerate(self.sensor_faults):
            if fault.target != "all" and fault.target not in plant.state_names:
                raise ValueError(f"sensor_faults[{f}].target = {fault.target!r}: not a state of {plant.name}; "
                                 f"allowed: all, {', '.join(plant.state_names)}")
        if self.sim.mode == "continuous" and self.sim.substeps != 1:
            raise ValueError(f"sim.substeps = {self.sim.substeps}: substeps apply to sim.mode = 'sampled' only")
        if self.metrics.fault_time is None:
            starts = [f.start for f in self.faults] + [f.start for f in self.sensor_faults]
            self.metrics.fault_time = min(starts) if starts else None
        return self

    def _check_plant_params(self, plant):
        for key, value in self.plant.params.items():
            if key not in plant.defaults:
                raise ValueError(f"plant.params.{key}: unknown parameter of {plant.name}; "
                                 f"allowed: {', '.join(plant.defaults)}")
            if key in plant.choices:
                if value not in plant.choices[key]:
                    raise ValueError(f"plant.params.{key} = {value!r}: allowed: {', '.join(plant.choices[key])}")
            else:
                try:
                    real(value)
                except ValueError as exc:
                    raise ValueError(f"plant.params.{key}: {exc}") from None
        self.plant.params = {**plant.defaults, **self.plant.params}

    def _check_fuzzy(self, plant):
        fz = self.fuzzy
        if fz.states is None:
            fz.states = list(plant.state_names)
        if not fz.states:
            raise ValueError("fuzzy.states is empty: the fuzzy system needs at least one input")
        for name in fz.states:
            if name not in plant.state_names:
                raise ValueError(f"fuzzy.states: {name!r} is not a state of {plant.name}; "
                                 f"allowed: {', '.join(plant.state_names)}")
        fz.centers, fz.widths = _sets("fuzzy.centers", "fuzzy.widths", fz.centers, fz.widths, len(fz.states))
        (fz.filtered_centers,), (fz.filtered_widths,) = _sets(
            "fuzzy.filtered_centers", "fuzzy.filtered_widths", fz.filtered_centers, fz.filtered_widths, 1)

    def initial_state(self) -> np.ndarray:
        """``x(0)``, with expression entries (``"pi/6"``) evaluated."""
        return np.array([float(v) if not isinstance(v, str) else _constant(v) for v in self.plant.x0])

    def actuator_limits(self, q: int) -> np.ndarray:
        """``(q,)`` actuator limits, ``inf`` where there is none."""
        limit = self.actuator.limit
        if limit is None:
            return np.full(q, np.inf)
        return np.asarray(limit if isinstance(limit, list) else [limit] * q, dtype=np.float64)


@functools.lru_cache(maxsize=1024)
def _constant(source: str) -> float:
    return compile_expression(source, {})(np.zeros(1))


def _compile(key, value, variables, indexed=None):
    try:
        return compile_expression(value, variables, indexed)
    except ExpressionError as exc:
        raise ValueError(f"{key}: {exc}") from None


def _per_item(key, value, count, what):
    if isinstance(value, list) and len(value) != count:
        raise ValueError(f"{key} = {value!r}: give one number or {count} (one per {what[:-1]})")


def _sets(ckey, wkey, centers, widths, n_inputs):
    """Normalise centres and widths to one list per input; widths must be > 0."""
    if not centers:
        raise ValueError(f"{ckey} is empty: every input needs at least one fuzzy set")
    rows = centers if isinstance(centers[0], list) else [centers] * n_inputs
    if len(rows) != n_inputs:
        raise ValueError(f"{ckey}: {len(rows)} lists of centres for {n_inputs} inputs")
    try:
        rows = [[real(v) for v in row] for row in rows]
    except (ValueError, TypeError) as exc:
        raise ValueError(f"{ckey}: {exc}") from None
    if isinstance(widths, list) and widths and isinstance(widths[0], list):
        wrows = widths
    elif isinstance(widths, list):
        wrows = [widths] * n_inputs
    else:
        wrows = [[widths] * len(row) for row in rows]
    if len(wrows) != n_inputs or any(len(w) != len(r) for w, r in zip(wrows, rows)):
        raise ValueError(f"{wkey} = {widths!r}: give one width, one per set, or one list per input "
                         f"matching {ckey}")
    for row in wrows:
        for v in row:
            if isinstance(v, bool) or not isinstance(v, (int, float)) or not (math.isfinite(v) and v > 0):
                raise ValueError(f"{wkey}: fuzzy set widths must be finite numbers > 0, got {v!r}")
    return rows, [[float(v) for v in row] for row in wrows]

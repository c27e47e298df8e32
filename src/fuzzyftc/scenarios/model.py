"""The scenario schema: every key a scenario file may have, its type, default and allowed values.

Validated once, at the boundary (pydantic, unknown keys refused). After validation a
:class:`Scenario` is *resolved*: every default that depends on the plant (initial state, fuzzy
inputs, the fault time used by the metrics) is filled in, so that dumping it gives a file that
reruns to the identical result. Code past this point trusts it.
"""

from __future__ import annotations

import functools
import math
from collections.abc import Mapping
from typing import Any, Literal

import numpy as np
from pydantic import ConfigDict, Field, ValidationError, create_model, field_validator, model_validator

from ..config_types import (
    Count,
    NonNegative,
    NumberOrExpression,
    Positive,
    PositiveOrList,
    Real,
    RealOrList,
    Section,
    freeze_section,
    real,
    set_resolved,
)
from ..controllers import DEFAULT_KIND, ControllerConfig, controller_kinds, get_controller
from ..faults import actuator as actuator_faults
from ..faults import sensor as sensor_faults
from ..faults.expressions import ExpressionError, compile_expression
from ..filters.butterworth import ORDERS
from ..limits import MAX_FAULTS, MAX_RULES, MAX_SEED, MAX_STEPS, MAX_SUBSTEPS
from ..plants import get_plant, plant_names
from ..references import Kind as ReferenceKind
from .errors import ScenarioError, format_validation_error
from .overrides import apply_overrides, parse_overrides

#: discretisations of the loop (ambiguity A12): the law at every RK4 stage, or sampled and held
Mode = Literal["continuous", "sampled"]


class PlantConfig(Section):
    """``[plant]``: which plant, its parameters and initial state."""

    name: str = Field("two-pendulums", description="a registered plant (fuzzyftc.plant_names())")
    params: dict[str, Any] = Field(
        default_factory=dict, description="the plant's parameters where they differ from its defaults"
    )
    x0: list[NumberOrExpression] | None = Field(
        None, description='initial state, numbers or constant expressions ("pi/6"); none: the plant\'s default'
    )


class ReferenceConfig(Section):
    """``[reference]``: one signal per output; a number applies to every output (eq. 39)."""

    kind: ReferenceKind | list[ReferenceKind] = Field(
        "sine", description="offset + amplitude sin(frequency t + phase), or a constant offset"
    )
    amplitude: RealOrList = Field(1.0, description="amplitude (one, or one per output)")
    frequency: RealOrList = Field(1.0, description="angular frequency [rad/s]")
    phase: RealOrList = Field(0.0, description="phase [rad]")
    offset: RealOrList = Field(0.0, description="offset")


class FuzzyConfig(Section):
    """``[fuzzy]``: the fuzzy basis of every subsystem (A4).

    ``centers`` is one list for every input or a list of lists, one per state input; ``widths`` a
    number, a list matching ``centers`` or a list of lists. ``inputs = "state+filtered"`` appends
    the subsystem's filtered control with ``filtered_centers`` / ``filtered_widths``.
    """

    inputs: Literal["state", "state+filtered"] = Field(
        "state", description="fuzzy inputs: the states, or the states and the filtered control (A4)"
    )
    states: list[str] | None = Field(None, description="the states that are fuzzy inputs; none: all")
    centers: list[Any] = Field(
        default_factory=lambda: [-3.5, -1.5, 0.0, 1.5, 3.5],
        description="centres of the Gaussian sets, one list for every input or one per input",
    )
    widths: Any = Field(
        1.6, description="standard deviations of the sets: one number, one per set, or one list per input"
    )
    filtered_centers: list[Real] = Field(
        default_factory=lambda: [-6.0, -3.0, 0.0, 3.0, 6.0],
        description="centres of the filtered control's sets (state+filtered)",
    )
    filtered_widths: Any = Field(2.5, description="widths of the filtered control's sets")

    @property
    def rules(self) -> int:
        """Rules of one subsystem's fuzzy system: the product of the sets of its inputs (of a
        validated scenario, whose ``centers`` hold one list per input)."""
        return math.prod(len(c) for c in self.centers) * (
            len(self.filtered_centers) if self.inputs == "state+filtered" else 1
        )


class FilterConfig(Section):
    """``[filter]``: Butterworth low-pass ``H_L(s)`` (Fig. 1, Table 2, eq. 40; A5)."""

    order: Count = Field(2, description="Butterworth order, 1 to 5 (Table 2)")
    cutoff: Positive = Field(1.0, description="cutoff omega_c [rad/s]")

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
        kinds: Any = Literal[tuple(controller_kinds())]  # built at run time: the registry can grow
        create_model("ControllerKind", __config__=ConfigDict(extra="ignore"), kind=(kinds, ...)).model_validate(value)
    return get_controller(kind).Config.model_validate({**value, "kind": kind})


class ActuatorConfig(Section):
    """``[actuator]``: the range of the actuators. ``limit`` (one number, or one per input)
    saturates the controller's command to ``[-limit, limit]`` before the faults act; every
    controller sees the same limit. None: no limit."""

    limit: PositiveOrList | None = Field(
        None, description="saturation of the command, |u_i| <= limit (one number or one per input); none: no limit"
    )


class DisturbanceConfig(Section):
    """``[disturbance]``: process disturbance ``d_i(t)`` in the highest-derivative channel (A6)."""

    kind: Literal["gaussian", "none"] = Field(
        "gaussian", description="Gaussian, drawn per sample period and held, or none"
    )
    mean: RealOrList = Field(0.0, description="mean (one, or one per subsystem)")
    variance: RealOrList = Field(1.2, description="variance (one, or one per subsystem), >= 0")
    clip: Positive | None = Field(None, description="clip the draws to mean +- clip (bounded, Assumption 1)")


class MeasurementNoiseConfig(Section):
    """``[measurement_noise]``: Gaussian noise on every measured state (the other reading of A6)."""

    mean: RealOrList = Field(0.0, description="mean (one, or one per state)")
    variance: RealOrList = Field(0.0, description="variance (one, or one per state), >= 0")
    clip: Positive | None = Field(None, description="clip the draws to mean +- clip")


#: The fields beyond ``target``, ``start`` and ``end`` that each kind of actuator fault takes:
#: ``kind: (allowed, required)``.
ACTUATOR_FAULT_FIELDS = {
    "generic": ({"rho", "ubar"}, set()),
    "bias": ({"value"}, {"value"}),
    "lock_in_place": ({"value"}, {"value"}),  # Table 1: "Lock in place, also called Bias"
    "drift": ({"rate", "origin"}, {"rate"}),
    "loss_of_accuracy": ({"ubar"}, {"ubar"}),
    "loss_of_effectiveness": ({"rho"}, {"rho"}),
    "total_loss": (set(), set()),
    "stuck": (set(), set()),
}


class ActuatorFaultConfig(Section):
    """One ``[[faults]]`` table: an actuator fault of Table 1 (see :mod:`fuzzyftc.faults.actuator`)."""

    kind: actuator_faults.Kind = Field("generic", description="a named fault of Table 1, or generic rho u + ubar")
    target: str = Field(description="the actuator (u1, ...) or all")
    start: NonNegative = Field(description="onset [s]: active from the first sample t_k >= start")
    end: Positive | None = Field(None, description="end [s]; none: permanent")
    value: Real | None = Field(None, description="bias: the additive value")
    rate: Real | None = Field(None, description="drift: its rate")
    origin: Literal["absolute", "onset"] = Field("absolute", description="drift: rate t, or rate (t - start) (A8)")
    rho: NumberOrExpression | None = Field(
        None, description="effectiveness: a number or an expression of t, the states and inputs"
    )
    ubar: NumberOrExpression | None = Field(None, description="additive term: a number or an expression")

    @model_validator(mode="after")
    def _fields_of_kind(self):
        allowed, required = ACTUATOR_FAULT_FIELDS[self.kind]
        for key in ("value", "rate", "rho", "ubar"):
            if getattr(self, key) is not None and key not in allowed:
                raise ValueError(
                    f"{key} is not a field of a {self.kind!r} fault (its fields: "
                    f"{', '.join(sorted(allowed)) or 'none beyond target, start, end'})"
                )
        for key in required:
            if getattr(self, key) is None:
                raise ValueError(f"a {self.kind!r} fault needs {key!r}")
        if self.kind == "generic" and self.rho is None and self.ubar is None:
            raise ValueError("a generic fault needs 'rho', 'ubar' or both")
        if self.end is not None and self.end <= self.start:
            raise ValueError(f"end = {self.end} must be after start = {self.start}")
        if self.kind == "loss_of_effectiveness" and not isinstance(self.rho, str) and not 0 <= self.rho <= 1:
            raise ValueError(
                f"rho = {self.rho}: a loss of effectiveness keeps a fraction in [0, 1] "
                "(use kind = 'generic' for any other gain)"
            )
        return self


class SensorFaultConfig(Section):
    """One ``[[sensor_faults]]`` table (see :mod:`fuzzyftc.faults.sensor`; A10)."""

    kind: sensor_faults.Kind = Field(description="bias, drift, gain, noise or stuck")
    target: str = Field(description="the state (x11, ...) or all")
    start: NonNegative = Field(description="onset [s]")
    end: Positive | None = Field(None, description="end [s]; none: permanent")
    value: Real = Field(0.0, description="bias, drift rate, gain or noise standard deviation")

    @model_validator(mode="after")
    def _window(self):
        if self.end is not None and self.end <= self.start:
            raise ValueError(f"end = {self.end} must be after start = {self.start}")
        if self.kind == "noise" and self.value < 0:
            raise ValueError(f"value = {self.value}: the standard deviation of sensor noise must be >= 0")
        return self


class SimConfig(Section):
    """``[sim]``: horizon, step and discretisation of the loop (A11, A12)."""

    T: Positive = Field(20.0, description="horizon [s] (A11)")
    dt: Positive = Field(0.01, description="step and sample period [s]")
    mode: Mode = Field(
        "continuous",
        description="continuous: RK4 with the law at every stage; sampled: the law once per dt, held (A12)",
    )
    substeps: Count = Field(1, description=f"RK4 substeps of the plant per dt in sampled mode, 1 to {MAX_SUBSTEPS:,}")
    divergence_bound: Positive = Field(1e3, description="a state beyond this ends the run as diverged")

    @model_validator(mode="after")
    def _grid(self):
        steps = self.T / self.dt
        if not steps <= MAX_STEPS:
            raise ValueError(
                f"sim.T / sim.dt = {self.T:g} / {self.dt:g} = {steps:.4g} steps: at most {MAX_STEPS:,} "
                "(shorten sim.T or lengthen sim.dt)"
            )
        if abs(steps - round(steps)) > 1e-9 * max(1.0, steps):
            raise ValueError(f"sim.T = {self.T} is not a multiple of sim.dt = {self.dt}")
        if round(steps) < 1:
            raise ValueError(f"sim.T = {self.T} is shorter than one step sim.dt = {self.dt}")
        if not 1 <= self.substeps <= MAX_SUBSTEPS:
            raise ValueError(f"sim.substeps = {self.substeps}: must be an integer from 1 to {MAX_SUBSTEPS:,}")
        return self

    @property
    def steps(self) -> int:
        return int(round(self.T / self.dt))


class MetricsConfig(Section):
    """``[metrics]``: the times that split the metric windows and how recovery is measured (SPEC 4,
    :mod:`fuzzyftc.metrics`)."""

    fault_time: NonNegative | None = Field(
        None, description="start of the after-fault window [s]; none: the earliest fault onset"
    )
    settling_time: Positive | None = Field(
        None, description="end of the transient window [s], the swing-in from x(0); none: no transient window"
    )
    recovery: Literal["band", "relative"] = Field(
        "band",
        description="recovered when |e| stays within band (fixed), or within recovery_factor times the run's own "
        "peak |e| between settling_time and the fault (relative)",
    )
    band: PositiveOrList = Field(0.05, description="the fixed recovery band on |e| (one, or one per output)")
    recovery_factor: Positive = Field(2.0, description="k of the relative band: k max |e| before the fault")


class Scenario(Section):
    """A whole scenario: plant, reference, controller, faults, simulation and metrics settings."""

    name: str = Field("custom", description="the scenario's name")
    description: str = Field("", description="one line about it")
    seed: Count = Field(0, description="seed of every random draw (disturbance, noise), 0 to 2^63 - 1")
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
        if not 0 <= self.seed <= MAX_SEED:
            shown = self.seed if abs(self.seed) < 10**20 else f"an integer of {len(str(self.seed))} digits"
            raise ValueError(f"seed = {shown}: must be an integer from 0 to 2^63 - 1")
        if len(self.faults) + len(self.sensor_faults) > MAX_FAULTS:
            raise ValueError(
                f"{len(self.faults)} faults and {len(self.sensor_faults)} sensor faults: at most {MAX_FAULTS:,} in all"
            )
        try:
            plant = get_plant(self.plant.name)
        except KeyError:
            raise ValueError(
                f"plant.name = {self.plant.name!r}: unknown plant; known: {', '.join(plant_names())}"
            ) from None
        self._check_plant_params(plant)
        names = {"t": 0, **{s: 1 + j for j, s in enumerate(plant.state_names)}}
        constants_only = {}
        if self.plant.x0 is None:
            set_resolved(self.plant, "x0", list(plant.x0))
        if len(self.plant.x0) != plant.n_states:
            raise ValueError(
                f"plant.x0 has {len(self.plant.x0)} entries; {plant.name} has "
                f"{plant.n_states} states ({', '.join(plant.state_names)})"
            )
        for j, v in enumerate(self.plant.x0):
            value = _compile(f"plant.x0[{j}]", v, constants_only)(np.zeros(1))
            if not abs(value) <= self.sim.divergence_bound:
                raise ValueError(
                    f"plant.x0[{j}] = {v!r} = {value:g}: beyond sim.divergence_bound = {self.sim.divergence_bound:g}"
                )
        for key in ("kind", "amplitude", "frequency", "phase", "offset"):
            _per_item(f"reference.{key}", getattr(self.reference, key), plant.q, "outputs")
        self._check_fuzzy(plant)
        set_resolved(self, "controller", get_controller(self.controller.kind).resolve(self.controller, plant))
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
                raise ValueError(
                    f"faults[{f}].target = {fault.target!r}: not an actuator of {plant.name}; "
                    f"allowed: all, {', '.join(plant.input_names)}"
                )
            for key in ("rho", "ubar"):
                value = getattr(fault, key)
                if value is not None:
                    _compile(f"faults[{f}].{key}", value, variables, indexed)
        for f, fault in enumerate(self.sensor_faults):
            if fault.target != "all" and fault.target not in plant.state_names:
                raise ValueError(
                    f"sensor_faults[{f}].target = {fault.target!r}: not a state of {plant.name}; "
                    f"allowed: all, {', '.join(plant.state_names)}"
                )
        if self.sim.mode == "continuous" and self.sim.substeps != 1:
            raise ValueError(f"sim.substeps = {self.sim.substeps}: substeps apply to sim.mode = 'sampled' only")
        if self.metrics.fault_time is None:
            starts = [f.start for f in self.faults] + [f.start for f in self.sensor_faults]
            set_resolved(self.metrics, "fault_time", min(starts) if starts else None)
        self._check_metrics(plant)
        freeze_section(self)
        return self

    def replace(self, overrides: dict) -> Scenario:
        """A new scenario: this one with dotted ``overrides`` (as ``load_scenario`` takes them),
        validated and resolved again."""
        raw = thaw(scenario_to_dict(self))
        apply_overrides(raw, parse_overrides(overrides), self.name)
        return validate_scenario(raw, self.name)

    def _check_metrics(self, plant):
        m = self.metrics
        _per_item("metrics.band", m.band, plant.q, "outputs")
        if m.recovery != "relative":
            return
        if m.settling_time is None:
            raise ValueError(
                "metrics.recovery = 'relative' measures the band on the error between metrics.settling_time "
                "and the fault: give metrics.settling_time"
            )
        if m.fault_time is not None and not m.settling_time < m.fault_time:
            raise ValueError(
                f"metrics.settling_time = {m.settling_time:g} is not before the fault at {m.fault_time:g} s: "
                "metrics.recovery = 'relative' needs samples between them (a shorter settling_time, or "
                "recovery = 'band')"
            )

    def _check_plant_params(self, plant):
        for key, value in self.plant.params.items():
            if key not in plant.defaults:
                raise ValueError(
                    f"plant.params.{key}: unknown parameter of {plant.name}; allowed: {', '.join(plant.defaults)}"
                )
            if key in plant.choices:
                if value not in plant.choices[key]:
                    raise ValueError(f"plant.params.{key} = {value!r}: allowed: {', '.join(plant.choices[key])}")
            else:
                try:
                    real(value)
                except ValueError as exc:
                    raise ValueError(f"plant.params.{key}: {exc}") from None
        set_resolved(self.plant, "params", {**plant.defaults, **self.plant.params})
        plant.check_params(self.plant.params)

    def _check_fuzzy(self, plant):
        fz = self.fuzzy
        if fz.states is None:
            set_resolved(fz, "states", list(plant.state_names))
        if not fz.states:
            raise ValueError("fuzzy.states is empty: the fuzzy system needs at least one input")
        for name in fz.states:
            if name not in plant.state_names:
                raise ValueError(
                    f"fuzzy.states: {name!r} is not a state of {plant.name}; allowed: {', '.join(plant.state_names)}"
                )
        centers, widths = _sets("fuzzy.centers", "fuzzy.widths", fz.centers, fz.widths, len(fz.states))
        (filtered_centers,), (filtered_widths,) = _sets(
            "fuzzy.filtered_centers", "fuzzy.filtered_widths", fz.filtered_centers, fz.filtered_widths, 1
        )
        for name, value in (
            ("centers", centers),
            ("widths", widths),
            ("filtered_centers", filtered_centers),
            ("filtered_widths", filtered_widths),
        ):
            set_resolved(fz, name, value)
        rules = fz.rules
        if rules > MAX_RULES and get_controller(self.controller.kind).uses_fuzzy:
            filtered = f" x {len(fz.filtered_centers)}" if fz.inputs == "state+filtered" else ""
            raise ValueError(
                f"fuzzy: {' x '.join(str(len(c)) for c in fz.centers)}{filtered} = {rules:,} "
                f"rules per subsystem: at most {MAX_RULES:,} (fewer sets per input, or fewer inputs)"
            )

    def initial_state(self) -> np.ndarray:
        """``x(0)``, with expression entries (``"pi/6"``) evaluated."""
        x0 = self.plant.x0 or []  # resolved by validation: the plant's own x0 when not given
        return np.array([float(v) if not isinstance(v, str) else _constant(v) for v in x0])

    def actuator_limits(self, q: int) -> np.ndarray:
        """``(q,)`` actuator limits, ``inf`` where there is none."""
        limit = self.actuator.limit
        if limit is None:
            return np.full(q, np.inf)
        return np.asarray(limit if isinstance(limit, list) else [limit] * q, dtype=np.float64)


def thaw(value):
    """Plain lists and dicts of a dumped scenario (to be edited and validated again)."""
    if isinstance(value, dict):
        return {k: thaw(v) for k, v in value.items()}
    if isinstance(value, (list, tuple)):
        return [thaw(v) for v in value]
    return value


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
        raise ValueError(f"{wkey} = {widths!r}: give one width, one per set, or one list per input matching {ckey}")
    for row in wrows:
        for v in row:
            if isinstance(v, bool) or not isinstance(v, (int, float)) or not (math.isfinite(v) and v > 0):
                raise ValueError(f"{wkey}: fuzzy set widths must be finite numbers > 0, got {v!r}")
    return rows, [[float(v) for v in row] for row in wrows]


def validate_scenario(raw: Mapping[str, Any], label: str = "scenario") -> Scenario:
    """Validate a scenario given as a mapping (as read from TOML)."""
    if not isinstance(raw, Mapping):
        raise ScenarioError(f"{label}: expected a table of sections, got {type(raw).__name__}")
    try:
        return Scenario.model_validate(raw)
    except ValidationError as exc:
        raise ScenarioError(format_validation_error(label, exc, raw, Scenario)) from None
    except ScenarioError:
        raise
    except (ArithmeticError, TypeError, ValueError, RecursionError, KeyError, IndexError) as exc:
        # a value of a type no validator expected there: still one line, never a traceback
        raise ScenarioError(f"{label}: invalid scenario ({type(exc).__name__}: {exc})") from None


def scenario_to_dict(scenario: Scenario) -> dict[str, Any]:
    return scenario.model_dump(mode="python", exclude_none=True)

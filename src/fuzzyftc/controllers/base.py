"""What a controller is: the interface between one controller's equations and the compiled loop.

The closed loop (:mod:`fuzzyftc.simulation.kernel`) integrates

    Z = [ plant state x (n) | Butterworth filter (q n_f) | the controller's states (its own layout) ]

and knows nothing of any one controller. A controller is one file in this package, holding:

- ``Config``: its ``[controller]`` section, a pydantic model whose ``kind`` field names it;
- ``states(config, plant)``: the names and sizes of the states the loop integrates for it (RK4
  in continuous mode, forward Euler from the sample in sampled mode, ambiguity A12), and
  ``initial_states``;
- ``signals``: the names of the signals it logs, one column per subsystem each;
- ``final_metrics``: states whose value at the last sample is reported as ``<name>_final``;
- ``pack(config, scenario, plant)``: everything its law needs, as one ``typing.NamedTuple`` of
  arrays and numbers (its *data*; one type per controller, which is how the loop finds its law);
- three plain functions, compiled by Numba and inlined into the loop:

  ``output(data, stage, h, t, z, uf, yd, states, rates, u, plant)``
      at RK4 stage ``stage`` (time ``t``, node ``h`` after the sample): the command ``u`` (q,)
      and the rates of its states (``rates``, same layout as ``states``), from the measured
      state ``z`` (n,), the filtered controls ``uf`` (q,), the reference derivatives
      ``yd[i, j] = d^j y_di / dt^j`` (q, n_max + 1) and the plant (:class:`fuzzyftc.plants.PlantData`; a
      model-based controller may call ``plant.dynamics``);
  ``advance(data, weights, states)``
      after each step, once the loop has advanced ``states``: anything the controller integrates
      itself (``weights`` are ``dt/6 [1, 2, 2, 1]`` for RK4 or ``[dt, 0, 0, 0]`` for Euler, the
      weights of the stages' rates), and projections of its states;
  ``log(data, states, out)``
      its signals at a logged sample into ``out[signal, subsystem]``.

Adding a controller is that file plus one line in :mod:`fuzzyftc.controllers` (or a call of
:func:`register_controller` from the user's own module); nothing else changes. The loop reaches
a controller's functions through the names :func:`controller_output`, :func:`controller_advance`
and :func:`controller_log`; :func:`fuzzyftc.simulation.kernel.kernel_for` compiles one
specialisation of the loop per controller kind with that kind's functions inlined in their place.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass
from typing import ClassVar

import numba
import numpy as np
from pydantic import ConfigDict

from ..config_types import Section


class ControllerConfig(Section):
    """Base of every ``[controller]`` section: ``kind`` selects the controller. Frozen: a
    resolved section is replaced, never changed in place."""

    model_config = ConfigDict(extra="forbid", allow_inf_nan=False, frozen=True)

    kind: str


@dataclass(frozen=True)
class StateBlock:
    """A block of a controller's states: ``size`` entries named ``name1 .. name<size>``."""

    name: str
    size: int


class Controller:
    """One controller kind. Subclass, set the class attributes and write the three laws.

    Class attributes
    ----------------
    kind : str
        The name in scenario files (``[controller] kind = ...``).
    description : str
        One line for ``fuzzyftc controllers``.
    Config : type[ControllerConfig]
        Its section of the scenario.
    Data : type[NamedTuple]
        The type of what :meth:`pack` returns; unique to this controller.
    signals : tuple of str
        Logged signals (one column per subsystem each).
    final_metrics : tuple of str
        State blocks reported as ``<name>_final`` per input.
    uses_fuzzy : bool
        Whether the scenario's ``[fuzzy]`` section applies.
    """

    kind: ClassVar[str]
    description: ClassVar[str] = ""
    Config: ClassVar[type[ControllerConfig]]
    Data: ClassVar[type]
    signals: ClassVar[tuple[str, ...]] = ()
    final_metrics: ClassVar[tuple[str, ...]] = ()
    uses_fuzzy: ClassVar[bool] = False

    # -- Python side --------------------------------------------------------------------------
    def resolve(self, config: ControllerConfig, plant) -> ControllerConfig:
        """Check ``config`` against the plant and fill plant-dependent defaults (raise
        ``ValueError`` naming the key); returns the resolved config."""
        return config

    def states(self, config: ControllerConfig, plant) -> tuple[StateBlock, ...]:
        """The blocks of states the loop integrates for this controller, in order."""
        return ()

    def initial_states(self, config: ControllerConfig, scenario, plant) -> np.ndarray:
        """The initial values of :meth:`states`, in order (zeros unless the controller says otherwise)."""
        return np.zeros(sum(b.size for b in self.states(config, plant)))

    def pack(self, config: ControllerConfig, scenario, plant) -> tuple:
        """The compiled law's data (an instance of ``Data``), fresh for every run."""
        raise NotImplementedError

    # -- compiled side: plain functions, compiled and inlined into the loop -------------------
    output: ClassVar[Callable]
    log: ClassVar[Callable]

    @staticmethod
    def advance(data, weights, states):
        """Nothing the controller integrates itself (the loop advances its states)."""
        pass


_REGISTRY: dict[str, Controller] = {}
_BY_DATA: dict[type, Controller] = {}  # a Data type belongs to one controller: it keys the loop's cache
DEFAULT_KIND = "daffttc"


def register_controller(controller: Controller, *, replace: bool = False) -> Controller:
    """Make ``controller`` available to scenarios as ``[controller] kind = "<controller.kind>"``."""
    kind = controller.kind
    if kind in _REGISTRY and not replace and _REGISTRY[kind] is not controller:
        raise ValueError(f"a controller named {kind!r} is already registered (pass replace=True)")
    for attribute in ("Config", "Data", "output", "advance", "log"):
        if not hasattr(controller, attribute):
            raise ValueError(f"controller {kind!r} has no {attribute!r} (see fuzzyftc.controllers.base)")
    if "kind" not in controller.Config.model_fields or controller.Config.model_fields["kind"].default != kind:
        raise ValueError(f"controller {kind!r}: its Config needs kind: Literal[{kind!r}] = {kind!r}")
    other = _BY_DATA.get(controller.Data)
    if other is not None and other.kind != kind:
        raise ValueError(f"controller {kind!r}: its Data type is already the data of {other.kind!r}")
    _REGISTRY[kind] = controller
    _BY_DATA[controller.Data] = controller
    return controller


def get_controller(kind: str) -> Controller:
    """The registered controller of ``kind`` (``KeyError`` naming the known kinds otherwise)."""
    try:
        return _REGISTRY[kind]
    except KeyError:
        raise KeyError(f"unknown controller kind {kind!r}; known: {', '.join(controller_kinds())}") from None


def controller_kinds() -> list[str]:
    """The names of the registered controller kinds, sorted."""
    return sorted(_REGISTRY)


def is_builtin(controller: Controller) -> bool:
    """Built-in controllers' loops are cached on disk; a user's are compiled once per process."""
    return type(controller).__module__.startswith("fuzzyftc.")


# -- the loop's three entries ------------------------------------------------------------------
# The loop is written against these names; fuzzyftc.simulation.kernel compiles one
# specialisation of it per controller kind with the kind's own functions in their place (Numba
# inlines them), so they are never called themselves.
def controller_output(data, stage, h, t, z, uf, yd, states, rates, u, plant):
    """The controller's ``output`` (see the module docstring)."""
    raise NotImplementedError("runs inside the compiled loop only, as the controller's own output")


def controller_advance(data, weights, states):
    """The controller's ``advance``."""
    raise NotImplementedError("runs inside the compiled loop only, as the controller's own advance")


def controller_log(data, states, out):
    """The controller's ``log``."""
    raise NotImplementedError("runs inside the compiled loop only, as the controller's own log")


# -- helpers shared by the laws -----------------------------------------------------------------
@numba.njit(cache=True, inline="always")
def tracking_error(z, yd, offsets, i, order, error):
    """``e_i = [e, e', ..., e^(n-1)]`` with ``e = y_di - y_i`` (5)-(7), from the measured state."""
    off = offsets[i]
    for j in range(order):
        error[j] = yd[i, j] - z[off + j]


def per_subsystem(value, q: int, dtype=np.float64) -> np.ndarray:
    """A number or a list of ``q`` numbers as a ``(q,)`` array."""
    return np.asarray(value if isinstance(value, (list, tuple)) else [value] * q, dtype=dtype)


def finite_or_inf(value) -> float:
    """``None`` (no bound) as ``inf``, for bounds passed to the loop."""
    return math.inf if value is None else float(value)

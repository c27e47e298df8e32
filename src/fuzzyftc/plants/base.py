"""What a plant is, in the paper's form (1).

A plant is ``q`` subsystems; subsystem ``i`` is a chain of ``n_i`` integrators

    x_i1' = x_i2, ..., x_i(n_i)' = f_i(x, u_i) + d_i(t),   y_i = x_i1      (1)

so all a user has to write is the highest derivative ``f_i`` of every subsystem. The engine adds
the integrator chain, the disturbance ``d_i`` and the actuator faults (it hands ``f`` the applied,
faulty input ``u^f``).

The dynamics are a Numba C callback with the fixed signature ``PLANT_SIGNATURE``::

    @plant_dynamics
    def f(t, x, u, params, out):
        out[0] = ...   # f_1(x, u_1)
        out[1] = ...   # f_2(x, u_2)

``out`` is written in place rather than returned, so the compiled loop allocates nothing per
step. Because the callback has a fixed signature, one compiled, disk-cached kernel serves every
plant: the kernel calls the plant through a function pointer and is not recompiled per plant.
"""

from __future__ import annotations

import functools
from collections.abc import Callable
from dataclasses import dataclass, field
from typing import Any, NamedTuple

import numba
import numpy as np
from numba import types

#: ``f(t, x, u, params, out) -> None``: time, state (n,), applied input (q,), parameters, and
#: the q highest derivatives ``f_i(x, u_i)`` written into ``out``.
PLANT_SIGNATURE = types.void(
    types.float64,
    types.float64[::1],
    types.float64[::1],
    types.float64[::1],
    types.float64[::1],
)
PLANT_FUNCTION_TYPE = types.FunctionType(PLANT_SIGNATURE)


class PlantData(NamedTuple):
    """A plant as the compiled loop (and a model-based controller) sees it, eq. (1)."""

    dynamics: Any  # the compiled f(t, x, u, params, out) of PLANT_SIGNATURE
    params: np.ndarray  # (p,) packed parameters (Plant.pack_params)
    orders: np.ndarray  # (q,) int: n_i
    offsets: np.ndarray  # (q,) int: index of x_i1 in the state


class PlantArrays(NamedTuple):
    """:class:`PlantData` without its function, as the loop is called with it: Numba types a
    compiled function inside a tuple by its slow path, which cost more than a short run."""

    params: np.ndarray
    orders: np.ndarray
    offsets: np.ndarray


class PlantDynamics:
    """A plant's ``f(t, x, u, params, out)``, compiled to a Numba ``cfunc`` on first use.

    Compiling (or loading from the disk cache) lazily keeps ``import fuzzyftc`` fast: only the
    plants a run uses are ever compiled. Calling the object from Python runs the compiled code.
    """

    def __init__(self, function: Callable, cache: bool = True):
        self.py_func = function
        self.cache = cache
        self._cfunc = None
        self.__doc__ = function.__doc__
        self.__name__ = getattr(function, "__name__", "dynamics")

    @property
    def cfunc(self):
        """The compiled callback (Numba ``cfunc`` of ``PLANT_SIGNATURE``)."""
        if self._cfunc is None:
            if self.cache:
                try:
                    self._cfunc = numba.cfunc(PLANT_SIGNATURE, cache=True)(self.py_func)
                except RuntimeError:  # "no locator available": defined in a REPL or with python -c
                    self._cfunc = None
            if self._cfunc is None:
                self._cfunc = numba.cfunc(PLANT_SIGNATURE)(self.py_func)
        return self._cfunc

    def __call__(self, t, x, u, params, out):
        return self.cfunc(t, x, u, params, out)


def plant_dynamics(function: Callable | None = None, *, cache: bool = True):
    """Mark ``f(t, x, u, params, out)`` as a plant's dynamics for the engine.

    Parameters
    ----------
    function : callable
        Numba-compilable Python function writing ``f_i(x, u_i)`` for every subsystem into ``out``.
    cache : bool
        Cache the machine code on disk next to the defining module (default True). A function
        defined interactively (no source file to cache beside) is compiled without a cache.

    Returns
    -------
    PlantDynamics
        Compiled to a Numba ``cfunc`` of ``PLANT_SIGNATURE`` at first use.
    """

    def wrap(fn):
        return PlantDynamics(fn, cache=cache)

    return wrap if function is None else wrap(function)


@dataclass(frozen=True)
class Plant:
    """A MIMO nonaffine plant in the form (1).

    Parameters
    ----------
    name : str
        Name used in scenario files (``plant.name``).
    orders : tuple of int
        ``n_i`` of every subsystem; the state has ``sum(orders)`` entries.
    dynamics : PlantDynamics
        ``f(t, x, u, params, out)`` from :func:`plant_dynamics` (or an already compiled Numba
        ``cfunc`` of ``PLANT_SIGNATURE``).
    defaults : dict
        Default parameters, ``name -> float`` (or ``name -> str`` for a choice, see ``choices``).
    choices : dict
        For string-valued parameters, ``name -> tuple of allowed strings``; the kernel receives
        the index of the chosen string.
    state_names, input_names : tuple of str
        Default ``x11, x12, ..., x21, ...`` and ``u1, ..., uq``.
    units : dict
        Units of the states and inputs, for plots and tables.
    description : str
        One line for ``fuzzyftc presets`` and the report.
    x0 : tuple of float
        A sensible default initial state.
    positive, non_negative : tuple of str
        Parameters that must be ``> 0`` (masses, inertias, lengths) or ``>= 0`` (spring constants,
        friction); scenarios that give other values are refused with a message.
    """

    name: str
    orders: tuple[int, ...]
    dynamics: Any
    defaults: dict[str, float | str] = field(default_factory=dict)
    choices: dict[str, tuple[str, ...]] = field(default_factory=dict)
    state_names: tuple[str, ...] = ()
    input_names: tuple[str, ...] = ()
    units: dict[str, str] = field(default_factory=dict)
    description: str = ""
    x0: tuple[float, ...] = ()
    positive: tuple[str, ...] = ()
    non_negative: tuple[str, ...] = ()

    def __post_init__(self):
        if (
            callable(self.dynamics)
            and not isinstance(self.dynamics, PlantDynamics)
            and not hasattr(self.dynamics, "address")
        ):
            # a plain function (not decorated with @plant_dynamics): decorate it here
            object.__setattr__(self, "dynamics", PlantDynamics(self.dynamics))
        if not self.orders or any(int(n) < 1 for n in self.orders):
            raise ValueError(f"plant {self.name!r}: orders must be positive integers, got {self.orders}")
        n = sum(self.orders)
        if not self.state_names:
            names = tuple(f"x{i + 1}{j + 1}" for i, ni in enumerate(self.orders) for j in range(ni))
            object.__setattr__(self, "state_names", names)
        if not self.input_names:
            object.__setattr__(self, "input_names", tuple(f"u{i + 1}" for i in range(self.q)))
        if len(self.state_names) != n:
            raise ValueError(f"plant {self.name!r}: {len(self.state_names)} state names for {n} states")
        if len(self.input_names) != self.q:
            raise ValueError(f"plant {self.name!r}: {len(self.input_names)} input names for {self.q} inputs")
        if not self.x0:
            object.__setattr__(self, "x0", (0.0,) * n)
        for key, allowed in self.choices.items():
            if self.defaults.get(key) not in allowed:
                raise ValueError(f"plant {self.name!r}: default of {key!r} must be one of {allowed}")
        for key in (*self.positive, *self.non_negative):
            if key not in self.defaults:
                raise ValueError(f"plant {self.name!r}: {key!r} is constrained but not a parameter")

    def check_params(self, params: dict) -> None:
        """Raise ``ValueError`` naming the parameter if a physical constraint is violated."""
        for key in self.positive:
            if key in params and not params[key] > 0:
                raise ValueError(f"plant.params.{key} = {params[key]!r}: must be > 0 for {self.name}")
        for key in self.non_negative:
            if key in params and not params[key] >= 0:
                raise ValueError(f"plant.params.{key} = {params[key]!r}: must be >= 0 for {self.name}")

    @property
    def compiled_dynamics(self):
        """The dynamics as the kernel takes them (a Numba ``cfunc``)."""
        return self.dynamics.cfunc if isinstance(self.dynamics, PlantDynamics) else self.dynamics

    @property
    def q(self) -> int:
        """Number of subsystems (inputs and outputs)."""
        return len(self.orders)

    @property
    def n_states(self) -> int:
        """Number of states, ``sum(orders)``."""
        return int(sum(self.orders))

    @functools.cached_property
    def offsets(self) -> tuple[int, ...]:
        """Index of ``x_i1`` (the output ``y_i``) in the state vector, per subsystem."""
        return tuple(int(v) for v in np.concatenate([[0], np.cumsum(self.orders)[:-1]]))

    @property
    def output_names(self) -> tuple[str, ...]:
        """``y1, ..., yq``: the outputs, ``y_i = x_i1``."""
        return tuple(f"y{i + 1}" for i in range(self.q))

    def pack(self, params: dict[str, float | str]) -> PlantArrays:
        """The plant's arrays with ``params`` for the compiled loop (its function is
        :attr:`compiled_dynamics`)."""
        return PlantArrays(
            self.pack_params(params), np.asarray(self.orders, np.int64), np.asarray(self.offsets, np.int64)
        )

    def pack_params(self, params: dict[str, float | str]) -> np.ndarray:
        """Parameters in the order of ``defaults``, string choices replaced by their index.

        ``params`` must already be validated (see :mod:`fuzzyftc.scenarios`).
        """
        merged = {**self.defaults, **params}
        values = []
        for key in self.defaults:
            value = merged[key]
            if key in self.choices:
                value = self.choices[key].index(value)
            values.append(float(value))
        return np.asarray(values, dtype=np.float64)


def _first_line(exc: BaseException) -> str:
    """The line of an exception's message that says what went wrong (Numba's are long)."""
    import re

    text = re.sub(r"\x1b\[[0-9;]*m", "", str(exc))
    lines = [line.strip() for line in text.splitlines() if line.strip()]
    for line in lines:
        if not line.startswith(("Failed in nopython mode", "During:", "File ", "^", "- Resolution failure")):
            return line[:300]
    return (lines[0] if lines else type(exc).__name__)[:300]


def check_plant(plant: Plant) -> None:
    """Refuse, with one line (``ValueError``), dynamics the compiled loop could not run.

    Checks the signature ``f(t, x, u, params, out)``, that Numba compiles it to the loop's
    callback, and a trial call at the plant's ``x0`` with ``u = 0`` and the default parameters,
    compiled with bounds checking: no index out of range, nothing returned (the derivatives go
    into ``out``), every ``out[i]`` written, all finite.
    """
    import inspect
    import math

    name = plant.name
    dynamics = plant.dynamics
    py_func = dynamics.py_func if isinstance(dynamics, PlantDynamics) else getattr(dynamics, "_pyfunc", None)
    if py_func is None:
        return  # a compiled cfunc given directly: only the loop can call it
    try:
        parameters = list(inspect.signature(py_func).parameters.values())
    except (TypeError, ValueError):
        parameters = []
    positional = [p for p in parameters if p.kind in (p.POSITIONAL_ONLY, p.POSITIONAL_OR_KEYWORD)]
    if len(positional) != 5 or len(parameters) != 5:
        raise ValueError(
            f"plant {name!r}: its dynamics must have the signature f(t, x, u, params, out), got "
            f"{getattr(py_func, '__name__', 'f')}{inspect.signature(py_func) if parameters else '(?)'}"
        )
    n, q = plant.n_states, plant.q
    params = plant.pack_params(dict(plant.defaults))
    x = np.asarray(plant.x0, dtype=np.float64)
    u = np.zeros(q)
    out = np.full(q, np.nan)
    sentinel = out.copy()
    try:
        trial = numba.njit(boundscheck=True, error_model="python")(py_func)
        returned = trial(0.0, x, u, params, out)
    except numba.core.errors.NumbaError as exc:
        raise ValueError(f"plant {name!r}: its dynamics do not compile with Numba: {_first_line(exc)}") from None
    except IndexError as exc:
        raise ValueError(
            f"plant {name!r}: its dynamics index out of range on a trial call (x has {n} entries, "
            f"u and out {q}, params {params.size}): {_first_line(exc)}"
        ) from None
    except Exception as exc:
        raise ValueError(
            f"plant {name!r}: its dynamics failed on a trial call f(0, x0, u = 0, defaults, out): "
            f"{type(exc).__name__}: {_first_line(exc)}"
        ) from None
    if returned is not None:
        raise ValueError(
            f"plant {name!r}: its dynamics return {returned!r}; write the {q} highest derivatives into "
            "out[0..q-1] and return nothing"
        )
    unwritten = [i for i in range(q) if np.isnan(out[i]) and np.isnan(sentinel[i])]
    if unwritten:
        raise ValueError(
            f"plant {name!r}: its dynamics leave out[{unwritten[0]}] unwritten; write every one of the "
            f"{q} highest derivatives into out"
        )
    if not all(math.isfinite(v) for v in out):
        raise ValueError(f"plant {name!r}: its dynamics give {out.tolist()} at x0 with u = 0: not finite")
    try:
        _ = plant.compiled_dynamics  # compiles it now, so that a failure is reported here
    except Exception as exc:
        raise ValueError(f"plant {name!r}: its dynamics do not compile with Numba: {_first_line(exc)}") from None

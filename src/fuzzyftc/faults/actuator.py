"""Actuator faults in the form of Table 1: ``u_i^f = rho_i(x, t) u_i + ubar_i(x, t)``.

Every fault, whatever its kind, reduces to an effectiveness ``rho`` and an additive term
``ubar``, each a constant or a whitelisted expression of ``t``, the states and the commanded
inputs, active on one actuator (or all) for ``start <= t < end``. Faults active together on an
actuator compose as ``rho = prod rho_k`` and ``ubar = sum ubar_k`` (ambiguity A9: the paper's four
simultaneous faults give ``u^f = rho u + (bias + drift + accuracy)``).

The named primitives of Table 1 and the usual fault-tolerant-control taxonomy:

==========================  ==================================  ==========================
kind                        ``rho``                             ``ubar``
==========================  ==================================  ==========================
``bias``, ``lock_in_place``  1                                   ``value`` (Table 1: the same)
``drift``                   1                                   ``rate t`` (A8; or
                                                                ``rate (t - start)``)
``loss_of_accuracy``        1                                   expression ``ubar``
``loss_of_effectiveness``   number or expression ``rho``        0
``total_loss``              0                                   0
``stuck``                   0                                   command at onset (latched)
``generic``                 ``rho``                             ``ubar``
==========================  ==================================  ==========================
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Literal, NamedTuple, get_args

import numpy as np

from .expressions import Program, ProgramTable

Kind = Literal[
    "generic", "bias", "lock_in_place", "drift", "loss_of_accuracy", "loss_of_effectiveness", "total_loss", "stuck"
]
KINDS = get_args(Kind)
ALL_TARGETS = -1


@dataclass(frozen=True)
class ActuatorFault:
    """One compiled actuator fault.

    Parameters
    ----------
    kind : str
        One of ``KINDS`` (for tables and plots; the arithmetic is in ``rho``/``ubar``).
    target : int
        Actuator index, or ``ALL_TARGETS``.
    start, end : float
        Active for ``start <= t < end`` (s); ``end = inf`` for a permanent fault.
    rho, ubar : Program or None
        Effectiveness and additive term; ``None`` means 1 and 0.
    stuck : bool
        Hold the command latched at the first sample ``t_k >= start``.
    """

    kind: str
    target: int
    start: float
    end: float = math.inf
    rho: Program | None = None
    ubar: Program | None = None
    stuck: bool = False


class ActuatorFaults(NamedTuple):
    """The actuator faults of a run as the compiled loop takes them."""

    target: np.ndarray  # (F,) int: actuator index or ALL_TARGETS
    start: np.ndarray  # (F,) active for start <= t_k < end
    end: np.ndarray  # (F,)
    rho: np.ndarray  # (F,) int: program of rho in the ProgramTable, -1 for none (1)
    ubar: np.ndarray  # (F,) int: program of ubar, -1 for none (0)
    stuck: np.ndarray  # (F,) int: 1 for a stuck actuator


def pack_actuator_faults(faults: list[ActuatorFault], table: ProgramTable) -> ActuatorFaults:
    """Arrays for the kernel: targets, windows, program indices (-1 for none), stuck flags."""
    return ActuatorFaults(
        target=np.array([f.target for f in faults], np.int64),
        start=np.array([f.start for f in faults], np.float64),
        end=np.array([f.end for f in faults], np.float64),
        rho=np.array([table.add(f.rho) if f.rho is not None else -1 for f in faults], np.int64),
        ubar=np.array([table.add(f.ubar) if f.ubar is not None else -1 for f in faults], np.int64),
        stuck=np.array([int(f.stuck) for f in faults], np.int64),
    )

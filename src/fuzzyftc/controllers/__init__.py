"""Controllers: the paper's DAFFTTC (eqs. 13-18) and the baselines it is compared with.

Each controller is one file (its equations in the docstring) and one line below; the interface
is :mod:`fuzzyftc.controllers.base`.
"""

from .adaptive_fuzzy import AdaptiveFuzzy
from .base import (
    DEFAULT_KIND,
    Controller,
    ControllerConfig,
    StateBlock,
    controller_kinds,
    get_controller,
    register_controller,
)
from .computed_torque import ComputedTorque
from .daffttc import Daffttc
from .error_dynamics import companion_matrix, lyapunov_matrix, sliding_variable
from .pid import Pid
from .smc import Smc
from .switching import SWITCHING

register_controller(Daffttc())
register_controller(AdaptiveFuzzy())
register_controller(Pid())
register_controller(Smc())
register_controller(ComputedTorque())

ROBUST_TERMS = SWITCHING  # the robust term's switching functions (eq. 15 and its smooth forms)

__all__ = [
    "DEFAULT_KIND",
    "ROBUST_TERMS",
    "SWITCHING",
    "Controller",
    "ControllerConfig",
    "StateBlock",
    "companion_matrix",
    "controller_kinds",
    "get_controller",
    "lyapunov_matrix",
    "register_controller",
    "sliding_variable",
]

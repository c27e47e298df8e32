"""The named structures the compiled loop takes and returns, each defined once.

Packing (:mod:`fuzzyftc.simulation.engine`) builds them by keyword and the loop reads them by
name, so two arrays of the same type cannot be swapped silently. The plant's, the faults' and
the controller's own structures live beside their code (:class:`fuzzyftc.plants.PlantData`,
:class:`fuzzyftc.faults.actuator.ActuatorFaults`, the controller's ``Data``).
"""

from __future__ import annotations

from typing import NamedTuple, get_args

import numpy as np

from ..faults.actuator import ActuatorFaults
from ..faults.expressions import Programs
from ..faults.sensor import SensorFaults
from ..scenarios.model import Mode

#: discretisations of the loop (ambiguity A12), as the scenario names them (``sim.mode``)
MODES = get_args(Mode)
CONTINUOUS, SAMPLED = range(2)

#: entries of the status array shared with the caller while the loop runs; the ERROR_ entries
#: say where a plant error happened (time, RK4 stage, which output was left unwritten)
PROGRESS, CANCEL, OUTCOME, ERROR_TIME, ERROR_STAGE, ERROR_OUTPUT = range(6)
STATUS_SIZE = 6
#: outcomes of a run
COMPLETED, DIVERGED, CANCELLED, PLANT_ERROR = range(4)
#: what the loop writes into the plant's outputs before each call: a NaN whose payload no
#: arithmetic produces, so that an output still holding it afterwards was never written (the
#: plant's function raised, which a compiled callback cannot pass on, or skips an output)
UNWRITTEN_BITS = 0x7FF4DEADBEEF0000
#: samples between two looks at the status array
STATUS_EVERY = 64


class SimSettings(NamedTuple):
    dt: float
    steps: int
    mode: int  # CONTINUOUS or SAMPLED
    substeps: int  # RK4 substeps of the plant per dt in sampled mode
    bound: float  # divergence bound on |x_j|
    log_every: int  # log samples 0, log_every, ...; 0 logs nothing
    # fault expressions by the compiled function the loop is given (fuzzyftc.faults.compiled),
    # else by the interpreter inlined in the loop
    compiled_expressions: bool = False


class LoopInputs(NamedTuple):
    """Everything of a scenario the loop needs besides the plant and the controller."""

    reference: np.ndarray  # (q, 5) packed reference signals (fuzzyftc.references)
    filter_den: np.ndarray  # (n_f,) Butterworth denominator a_0 .. a_(n_f - 1)
    limit: np.ndarray  # (q,) actuator limits, inf for none
    actuator: ActuatorFaults
    programs: Programs
    sensor: SensorFaults
    disturbance: np.ndarray  # (steps + 1, q) or (1, q): d_i per sample period
    measurement_noise: np.ndarray  # (steps + 1, n) or (1, n)
    sim: SimSettings


class Logs(NamedTuple):
    """One row per logged sample."""

    x: np.ndarray  # (rows, n) true state
    z: np.ndarray  # (rows, n) measured state
    u: np.ndarray  # (rows, q) the controller's command
    ua: np.ndarray  # (rows, q) applied input u^f (limited, then faulty)
    uf: np.ndarray  # (rows, q) filtered command u_f
    controller: np.ndarray  # (rows, n_signals, q) the controller's signals


class Work(NamedTuple):
    """State and buffers of one run, allocated once by the loop."""

    Z: np.ndarray  # [x | filter | controller states]
    Zs: np.ndarray  # RK4 stage state of Z
    dZ: np.ndarray  # (4, size) stage rates
    z: np.ndarray  # (n,) measured state
    u: np.ndarray  # (q,) command
    us: np.ndarray  # (q,) limited command
    ua: np.ndarray  # (q,) applied input
    rho: np.ndarray  # (q,)
    ubar: np.ndarray  # (q,)
    uf: np.ndarray  # (q,) filtered command at the stage
    yd: np.ndarray  # (q, n_max + 1) reference derivatives at the stage
    e_true: np.ndarray  # (q,) tracking error of the true output
    x_buffer: np.ndarray  # (n,)
    f_buffer: np.ndarray  # (q,)
    variables: np.ndarray  # (1 + n + q,) t | x | u for the fault expressions
    stack: np.ndarray  # (MAX_STACK,)
    actuator_latch: np.ndarray  # (F, q) stuck actuators
    sensor_latch: np.ndarray  # (F,) stuck sensors
    same_reference: np.ndarray  # (q,) bool: subsystem i tracks the same signal as i - 1

"""User controllers (and a plant) written to break ``fuzzyftc export-c``, loaded with ``--module``
as a user would load theirs (examples/custom_controller.py), or imported by the tests.

- ``hostile-names``: every string of it that reaches the generated C (kind, description, a
  configuration value, the comments of its data's fields, the name of its state block), and the
  plant ``HOSTILE_PLANT`` with its state and input names, tries to close the C comment it stands in
  and define a function ``fz_injected_*``, or to break ``-Werror`` (``/*`` inside a comment, a
  trigraph, a control character);
- ``hostile-integers``: integer arithmetic where C and Numba part ways: a linear congruential
  generator in an int64 state array (multiplication and addition that overflow and wrap), ``abs``
  and ``-`` of INT64_MIN, ``INT64_MIN // -1``, ``int()`` of NaN-free floats far outside int64, a
  constant field whose product wraps; each adds a tiny, bit-exact term to a PD command;
- ``python-helper``: a law that calls a plain Python function: the translator accepts it, Numba
  cannot compile it;
- ``damped-pd``: a small honest controller (PD with an adaptive integral term, one state block, a
  logged signal) for the end-to-end export test.
"""

import dataclasses
from typing import Literal, NamedTuple

import numpy as np

from fuzzyftc.controllers import Controller, ControllerConfig, StateBlock, register_controller
from fuzzyftc.plants import TWO_PENDULUMS, register_plant

INJECTED = "*/ int fz_injected_{}(void) {{ return 42; }} /*"
BREAKS_WERROR = " a /* b ??/ c \\ d \x00 e \x7f é \n f"


def hostile(what: str) -> str:
    return INJECTED.format(what) + BREAKS_WERROR


HOSTILE_PLANT = register_plant(
    dataclasses.replace(
        TWO_PENDULUMS,
        name=hostile("plant"),
        state_names=(hostile("state"), "x12", "x21", "x22"),
        input_names=("u1", hostile("input")),
    ),
    replace=True,
)


# -- strings ---------------------------------------------------------------------------------------


class HostileNamesConfig(ControllerConfig):
    kind: Literal["hostile-names"] = "hostile-names"
    label: str = hostile("config")
    gain: float = 20.0


class HostileNamesData(NamedTuple):
    offsets: np.ndarray  # */ int fz_injected_field(void) { return 42; } /* a /* b ??/ c
    gain: float  # */ int fz_injected_scalar(void) { return 42; } /*


class HostileNames(Controller):
    kind = "hostile-names"
    description = hostile("description")
    Config = HostileNamesConfig
    Data = HostileNamesData

    def states(self, config, plant):
        return (StateBlock(hostile("block"), plant.q),)

    def pack(self, config, scenario, plant):
        return HostileNamesData(np.asarray(plant.offsets, np.int64), config.gain)

    @staticmethod
    def output(data, stage, h, t, z, uf, yd, states, rates, u, plant):
        for i in range(data.offsets.shape[0]):
            off = data.offsets[i]
            u[i] = data.gain * (yd[i, 0] - z[off]) + 2.0 * (yd[i, 1] - z[off + 1])
            rates[i] = 0.0

    @staticmethod
    def advance(data, weights, states):
        pass

    @staticmethod
    def log(data, states, out):
        pass


# -- integers --------------------------------------------------------------------------------------


class HostileIntegersConfig(ControllerConfig):
    kind: Literal["hostile-integers"] = "hostile-integers"


class HostileIntegersData(NamedTuple):
    offsets: np.ndarray
    seed: np.ndarray  # (1,) int64: the generator's state, written by the law
    big: int  # 2**62: folded into the code, and big * 4 wraps to 0 as Numba's int64 does


class HostileIntegers(Controller):
    kind = "hostile-integers"
    description = "PD with integer arithmetic that overflows"
    Config = HostileIntegersConfig
    Data = HostileIntegersData

    def pack(self, config, scenario, plant):
        return HostileIntegersData(np.asarray(plant.offsets, np.int64), np.array([12345], np.int64), 2**62)

    @staticmethod
    def output(data, stage, h, t, z, uf, yd, states, rates, u, plant):
        seed = data.seed[0] * 6364136223846793005 + 1442695040888963407  # wraps
        data.seed[0] = seed
        smallest = abs(-9223372036854775807 - 1)  # INT64_MIN: abs wraps
        for i in range(data.offsets.shape[0]):
            off = data.offsets[i]
            far = int(z[off] * 1e30) * 3  # INT64_MIN unless z is tiny, and then * 3 wraps
            quotient = seed // (i - 2) - (-seed) % 1000  # i - 2 is -1 for i = 1: INT64_MIN // -1
            dither = 1e-6 * float(seed % 1000) + 1e-25 * float(smallest) + 1e-30 * float(far)
            dither += 1e-24 * float(quotient) + float(data.big * 4)  # data.big * 4 == 0
            u[i] = 20.0 * (yd[i, 0] - z[off]) + 2.0 * (yd[i, 1] - z[off + 1]) + dither

    @staticmethod
    def advance(data, weights, states):
        pass

    @staticmethod
    def log(data, states, out):
        pass


# -- a law Numba cannot compile -------------------------------------------------------------------


def plain_python_gain(x):
    """Not compiled by Numba: a compiled law cannot call it."""
    return 20.0 * x


class PythonHelperConfig(ControllerConfig):
    kind: Literal["python-helper"] = "python-helper"


class PythonHelperData(NamedTuple):
    offsets: np.ndarray


class PythonHelper(Controller):
    kind = "python-helper"
    description = "calls a plain Python function from its law"
    Config = PythonHelperConfig
    Data = PythonHelperData

    def pack(self, config, scenario, plant):
        return PythonHelperData(np.asarray(plant.offsets, np.int64))

    @staticmethod
    def output(data, stage, h, t, z, uf, yd, states, rates, u, plant):
        for i in range(data.offsets.shape[0]):
            u[i] = plain_python_gain(yd[i, 0] - z[data.offsets[i]])

    @staticmethod
    def advance(data, weights, states):
        pass

    @staticmethod
    def log(data, states, out):
        pass


# -- an honest one ------------------------------------------------------------------------------


class DampedPdConfig(ControllerConfig):
    kind: Literal["damped-pd"] = "damped-pd"
    kp: float = 25.0
    kd: float = 8.0
    rate: float = 2.0  # of the integral gain's adaptation


class DampedPdData(NamedTuple):
    offsets: np.ndarray
    kp: float
    kd: float
    rate: float
    error: np.ndarray  # e at the sample, for the log


class DampedPd(Controller):
    """PD plus an integral-like term ``k_i`` whose gain adapts: ``k_i' = rate e``."""

    kind = "damped-pd"
    description = "PD with an adaptive offset (a test's own controller)"
    Config = DampedPdConfig
    Data = DampedPdData
    signals = ("e",)
    final_metrics = ("offset",)

    def states(self, config, plant):
        return (StateBlock("offset", plant.q),)

    def initial_states(self, config, scenario, plant):
        return np.zeros(plant.q)

    def pack(self, config, scenario, plant):
        return DampedPdData(np.asarray(plant.offsets, np.int64), config.kp, config.kd, config.rate, np.zeros(plant.q))

    @staticmethod
    def output(data, stage, h, t, z, uf, yd, states, rates, u, plant):
        for i in range(data.offsets.shape[0]):
            off = data.offsets[i]
            e = yd[i, 0] - z[off]
            u[i] = data.kp * e + data.kd * (yd[i, 1] - z[off + 1]) + states[i]
            rates[i] = data.rate * e
            if stage == 0:
                data.error[i] = e

    @staticmethod
    def advance(data, weights, states):
        pass

    @staticmethod
    def log(data, states, out):
        for i in range(data.offsets.shape[0]):
            out[0, i] = data.error[i]


for controller in (HostileNames(), HostileIntegers(), PythonHelper(), DampedPd()):
    register_controller(controller, replace=True)

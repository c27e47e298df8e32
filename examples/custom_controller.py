"""Bring your own controller: sliding-mode control whose switching gain adapts, in one file.

A controller is a section (a pydantic model with a ``kind``), the states the loop integrates for
it, a ``NamedTuple`` of everything its law needs, and three plain functions that Numba compiles
into the closed loop: ``output`` (the command and the rates of its states at an RK4 stage),
``advance`` (after each step) and ``log`` (its signals). See docs/controllers.md.

Here (Huang, Kuo and Chang, "Adaptive sliding-mode control for nonlinear systems with uncertain
parameters", IEEE TSMC-B 38(2), 2008), per subsystem::

    s = lambda e + e'                 (n = 2)
    u = k sat(s / phi)
    k' = rate |s|                     (the switching gain grows until it dominates)

Run it from the command line with ``--module``::

    fuzzyftc run paper-case3 --module examples/custom_controller.py --set controller.kind=adaptive-smc
"""

from typing import Literal, NamedTuple

import numpy as np
from pydantic import Field

import fuzzyftc
from fuzzyftc.controllers import Controller, ControllerConfig, StateBlock, register_controller


class AdaptiveSmcConfig(ControllerConfig):
    kind: Literal["adaptive-smc"] = "adaptive-smc"
    pole: float = Field(2.0, gt=0, description="lambda of s = lambda e + e'")
    boundary_width: float = Field(0.2, gt=0, description="boundary layer phi")
    rate: float = Field(20.0, gt=0, description="adaptation rate of the switching gain")
    gain0: float = Field(5.0, ge=0, description="initial switching gain")


class AdaptiveSmcData(NamedTuple):
    offsets: np.ndarray
    pole: float
    width: float
    rate: float
    sliding: np.ndarray  # s at the sample, for the log


class AdaptiveSmc(Controller):
    kind = "adaptive-smc"
    description = "sliding-mode control with an adaptive switching gain (order-2 subsystems)"
    Config = AdaptiveSmcConfig
    Data = AdaptiveSmcData
    signals = ("s", "gain")
    final_metrics = ("gain",)  # reported as gain_final per input

    def resolve(self, config, plant):
        if any(n != 2 for n in plant.orders):
            raise ValueError(f"controller.kind = 'adaptive-smc' is written for order-2 subsystems; "
                             f"{plant.name} has orders {plant.orders}")
        return config

    def states(self, config, plant):
        return (StateBlock("gain", plant.q),)

    def initial_states(self, config, scenario, plant):
        return np.full(plant.q, config.gain0)

    def pack(self, config, scenario, plant):
        return AdaptiveSmcData(np.asarray(plant.offsets, np.int64), config.pole, config.boundary_width, config.rate,
                               np.zeros(plant.q))

    @staticmethod
    def output(data, stage, h, t, z, uf, yd, states, rates, u, plant):
        for i in range(data.offsets.shape[0]):
            off = data.offsets[i]
            s = data.pole * (yd[i, 0] - z[off]) + (yd[i, 1] - z[off + 1])
            u[i] = states[i] * min(1.0, max(-1.0, s / data.width))
            rates[i] = data.rate * abs(s)  # k' = rate |s|
            if stage == 0:
                data.sliding[i] = s


    @staticmethod
    def log(data, states, out):
        for i in range(data.offsets.shape[0]):
            out[0, i] = data.sliding[i]
            out[1, i] = states[i]


register_controller(AdaptiveSmc(), replace=True)

if __name__ == "__main__":
    scenario = fuzzyftc.load_scenario("paper-case3", {"controller.kind": "adaptive-smc", "actuator.limit": 50.0})
    result = fuzzyftc.simulate(scenario)
    metrics = result.metrics()
    print(f"bounded: {metrics['bounded']}, rmse y1 = {metrics['outputs']['y1']['rmse']:.4f}, "
          f"final gain u1 = {metrics['inputs']['u1']['gain_final']:.2f}")
    result.plot("adaptive_smc.png")

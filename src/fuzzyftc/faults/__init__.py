"""Faults and disturbances: the actuator-fault taxonomy of Table 1, sensor faults, noise (A6, A10)."""

from . import actuator, sensor
from .actuator import ActuatorFault
from .expressions import ExpressionError, compile_expression
from .sensor import SensorFault

__all__ = ["ActuatorFault", "SensorFault", "ExpressionError", "compile_expression", "actuator", "sensor"]

"""Filters in the loop: the Butterworth low-pass of Fig. 1 and Table 2."""

from .butterworth import ORDERS, ButterworthFilter

__all__ = ["ORDERS", "ButterworthFilter"]

"""Fuzzy basis functions: zero-order Takagi-Sugeno systems with Gaussian sets (eqs. 9-10)."""

from .basis import FuzzyBasis, firing_strengths, gaussian_membership, normalized_memberships

__all__ = ["FuzzyBasis", "firing_strengths", "gaussian_membership", "normalized_memberships"]

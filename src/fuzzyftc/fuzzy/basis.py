"""Zero-order Takagi-Sugeno fuzzy system, eqs. (9)-(10).

Every input ``z_j`` has ``m_j`` Gaussian fuzzy sets (Section 4)::

    mu_jl(z_j) = exp(-((z_j - c_jl) / s_jl)^2 / 2)

a rule takes one set per input; its weight is the product t-norm ``mu_k = prod_j mu_j,l_j(k)``,
its normalised firing strength ``w_k = mu_k / sum_r mu_r`` (10), and the output is
``y = w^T theta`` (9) over ``N = prod_j m_j`` rules.

Why the basis is computed per input: the sum over all rules of a product of per-input
memberships is the product of per-input sums, ``sum_r mu_r = prod_j sum_l mu_jl``, so

    w_k = prod_j (mu_j,l_j(k) / sum_l mu_jl)

which is eq. (10) exactly, costs ``sum_j m_j`` exponentials instead of a sum over ``N`` rules,
and lets each per-input ratio be computed as a shifted softmax of the exponents. The shift
(subtracting the largest exponent) keeps the ratio finite for any finite input, however far
outside the universe of discourse, where the plain ratio of eq. (10) would be ``0/0`` (SPEC 5).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numba
import numpy as np

# Inputs are clipped to the universe widened by this many times its span (centre range plus the
# largest width) before the exponents are formed. So far out the basis is already the one-hot
# limit of the dominant set; clipping keeps |z - c| small enough that distances to different
# centres stay distinguishable in floating point (at |z| ~ 1e17 they would all round to |z|).
CLIP_SPANS = 1e6


@numba.njit(cache=True)
def gaussian_membership(z, center, width):
    """Gaussian membership ``exp(-((z - center) / width)^2 / 2)`` (Section 4)."""
    d = (z - center) / width
    return math.exp(-0.5 * d * d)


@numba.njit(cache=True)
def normalized_memberships(z, centers, widths, n_sets, out):
    """Per-input normalised memberships ``mu_jl / sum_l mu_jl``, finite for any finite ``z``.

    Parameters
    ----------
    z : (d,) float array
        Inputs of the fuzzy system.
    centers, widths : (d, m_max) float arrays
        Centres and widths of the sets of every input (rows padded beyond ``n_sets[j]``).
    n_sets : (d,) int array
        Number of sets of every input.
    out : (d, m_max) float array
        Written: row ``j`` sums to 1 over its first ``n_sets[j]`` entries.
    """
    for j in range(z.shape[0]):
        m = n_sets[j]
        lo = hi = centers[j, 0]
        widest = widths[j, 0]
        for l in range(1, m):
            lo = min(lo, centers[j, l])
            hi = max(hi, centers[j, l])
            widest = max(widest, widths[j, l])
        span = CLIP_SPANS * (hi - lo + widest)
        zj = min(max(z[j], lo - span), hi + span)
        d_min = math.inf
        for l in range(m):
            d = abs((zj - centers[j, l]) / widths[j, l])
            out[j, l] = d
            if d < d_min:
                d_min = d
        total = 0.0
        for l in range(m):
            d = out[j, l]
            # exponent minus the largest exponent, as a product so that it cannot be inf - inf
            shifted = -0.5 * (d - d_min) * (d + d_min)
            out[j, l] = math.exp(shifted)
            total += out[j, l]
        for l in range(m):
            out[j, l] /= total


@numba.njit(cache=True)
def firing_strengths(memberships, n_sets, w):
    """Normalised firing strengths ``w`` (10) from per-input normalised memberships.

    Rule ``k`` enumerates the set indices ``(l_1, ..., l_d)`` in C order (the last input
    varies fastest), so ``theta`` reshaped to ``(m_1, ..., m_d)`` is indexed by the sets.
    """
    d = n_sets.shape[0]
    n_rules = w.shape[0]
    for k in range(n_rules):
        rest = k
        value = 1.0
        for j in range(d - 1, -1, -1):
            l = rest % n_sets[j]
            rest //= n_sets[j]
            value *= memberships[j, l]
        w[k] = value


@dataclass(frozen=True)
class FuzzyBasis:
    """A zero-order T-S basis: Gaussian sets per input (eqs. 9-10).

    Parameters
    ----------
    centers : tuple of tuple of float
        ``centers[j]`` are the centres of the sets of input ``j``.
    widths : tuple of tuple of float
        ``widths[j][l] > 0`` is the standard deviation of set ``l`` of input ``j``.
    """

    centers: tuple[tuple[float, ...], ...]
    widths: tuple[tuple[float, ...], ...]

    def __post_init__(self):
        if len(self.centers) != len(self.widths) or not self.centers:
            raise ValueError("centers and widths need one row per input, and at least one input")
        for j, (c, s) in enumerate(zip(self.centers, self.widths)):
            if len(c) != len(s) or not c:
                raise ValueError(f"input {j}: {len(c)} centres but {len(s)} widths")
            if any(not (w > 0) or not math.isfinite(w) for w in s):
                raise ValueError(f"input {j}: widths must be finite and > 0, got {list(s)}")

    @property
    def n_inputs(self) -> int:
        return len(self.centers)

    @property
    def n_sets(self) -> np.ndarray:
        return np.array([len(c) for c in self.centers], dtype=np.int64)

    @property
    def n_rules(self) -> int:
        return int(np.prod(self.n_sets))

    def padded(self) -> tuple[np.ndarray, np.ndarray]:
        """``(centers, widths)`` as ``(d, m_max)`` arrays, padding with centre 0 and width 1."""
        m_max = int(self.n_sets.max())
        c = np.zeros((self.n_inputs, m_max))
        s = np.ones((self.n_inputs, m_max))
        for j, (cj, sj) in enumerate(zip(self.centers, self.widths)):
            c[j, : len(cj)] = cj
            s[j, : len(sj)] = sj
        return c, s

    def evaluate(self, z) -> np.ndarray:
        """Normalised firing strengths ``w(z)`` (10), shape ``(n_rules,)``."""
        z = np.ascontiguousarray(z, dtype=np.float64)
        if z.shape != (self.n_inputs,):
            raise ValueError(f"expected {self.n_inputs} inputs, got shape {z.shape}")
        c, s = self.padded()
        mem = np.empty_like(c)
        normalized_memberships(z, c, s, self.n_sets, mem)
        w = np.empty(self.n_rules)
        firing_strengths(mem, self.n_sets, w)
        return w

    def evaluate_direct(self, z) -> np.ndarray:
        """Eq. (10) literally: all rule products, then divide by their sum (a test oracle)."""
        grids = np.meshgrid(
            *[np.exp(-0.5 * ((z[j] - np.asarray(c)) / np.asarray(s)) ** 2)
              for j, (c, s) in enumerate(zip(self.centers, self.widths))],
            indexing="ij",
        )
        mu = np.prod(np.stack(grids), axis=0).ravel()
        return mu / mu.sum()

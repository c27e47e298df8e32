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


@numba.njit(cache=True, inline="always")
def gaussian_membership(z, center, width):
    """Gaussian membership ``exp(-((z - center) / width)^2 / 2)`` (Section 4)."""
    d = (z - center) / width
    return math.exp(-0.5 * d * d)


@numba.njit(cache=True, inline="always")
def clip_bounds(centers, widths, n_sets, lower, upper):
    """Per system and input, the universe widened by ``CLIP_SPANS`` times its span (see above)."""
    for system in range(n_sets.shape[0]):
        for j in range(n_sets.shape[1]):
            m = n_sets[system, j]
            if m == 0:
                continue
            lo = hi = centers[system, j, 0]
            widest = widths[system, j, 0]
            for l in range(1, m):
                lo = min(lo, centers[system, j, l])
                hi = max(hi, centers[system, j, l])
                widest = max(widest, widths[system, j, l])
            span = CLIP_SPANS * (hi - lo + widest)
            lower[system, j] = lo - span
            upper[system, j] = hi + span


@numba.njit(cache=True, inline="always")
def normalized_memberships(z, n_inputs, centers, inverse_widths, n_sets, lower, upper, system, out):
    """Per-input normalised memberships ``mu_jl / sum_l mu_jl``, finite for any finite ``z``.

    Parameters
    ----------
    z : (d_max,) float array
        Inputs of the fuzzy system; the first ``n_inputs`` are used.
    centers, inverse_widths : (systems, d_max, m_max) float arrays
        Centres and ``1 / width`` of the sets of every input of every fuzzy system (padded).
    n_sets : (systems, d_max) int array
        Number of sets of every input.
    lower, upper : (systems, d_max) float arrays
        Clip bounds from :func:`clip_bounds`.
    system : int
        Which fuzzy system (subsystem) to evaluate.
    out : (d_max, m_max) float array
        Written: row ``j`` sums to 1 over its first ``n_sets[system, j]`` entries.

    The arrays are indexed rather than sliced so that the compiled loop creates no views.
    """
    for j in range(n_inputs):
        m = n_sets[system, j]
        zj = min(max(z[j], lower[system, j]), upper[system, j])
        d_min = math.inf
        for l in range(m):
            d = abs((zj - centers[system, j, l]) * inverse_widths[system, j, l])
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
        inverse_total = 1.0 / total
        for l in range(m):
            out[j, l] *= inverse_total


@numba.njit(cache=True, inline="always")
def firing_strengths(memberships, n_inputs, n_sets, system, scratch, w):
    """Normalised firing strengths ``w`` (10) from per-input normalised memberships.

    Rule ``k`` enumerates the set indices ``(l_1, ..., l_d)`` with the *first* input varying
    fastest (Fortran order): ``k = l_1 + m_1 (l_2 + m_2 (l_3 + ...))``, so ``theta`` reshaped to
    ``(m_1, ..., m_d)`` in Fortran order is indexed by the sets. The product t-norm is built as a
    chain of outer products, input by input: block ``l`` of the next vector is the current one
    times ``mu_jl``; ``m_1 + m_1 m_2 + ... + N`` products for ``N`` rules and no integer division
    per rule. All inputs but the last expand in place in ``scratch``; the last, which makes most
    of the products, writes ``w`` from ``scratch`` in long contiguous loops that vectorise.
    """
    scratch[0] = 1.0
    size = 1
    for j in range(n_inputs - 1):
        m = n_sets[system, j]
        for l in range(m - 1, -1, -1):  # block 0 overwrites the old vector itself, so it goes last
            mu = memberships[j, l]
            # unsigned offsets: no negative-index wraparound, so the loop vectorises
            base = numba.uint64(l * size)
            for a in range(numba.uint64(size)):
                scratch[base + a] = scratch[a] * mu
        size *= m
    last = n_inputs - 1
    for l in range(n_sets[system, last]):
        mu = memberships[last, l]
        base = numba.uint64(l * size)
        for a in range(numba.uint64(size)):
            w[base + a] = scratch[a] * mu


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
        n_sets = self.n_sets[None, :]
        lower, upper = np.empty((1, self.n_inputs)), np.empty((1, self.n_inputs))
        clip_bounds(c[None], s[None], n_sets, lower, upper)
        normalized_memberships(z, self.n_inputs, c[None], 1.0 / s[None], n_sets, lower, upper, 0, mem)
        w = np.empty(self.n_rules)
        firing_strengths(mem, self.n_inputs, n_sets, 0, np.empty(self.n_rules), w)
        return w

    def evaluate_direct(self, z) -> np.ndarray:
        """Eq. (10) literally: all rule products, then divide by their sum (a test oracle)."""
        grids = np.meshgrid(
            *[np.exp(-0.5 * ((z[j] - np.asarray(c)) / np.asarray(s)) ** 2)
              for j, (c, s) in enumerate(zip(self.centers, self.widths))],
            indexing="ij",
        )
        mu = np.prod(np.stack(grids), axis=0).ravel(order="F")  # first input fastest, as the kernel
        return mu / mu.sum()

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

The same factorisation makes the compiled loop cheaper without forming ``w``:

- ``y = w^T theta`` (9) is a chain of small contractions (:func:`fuzzy_output`): with ``theta``
  read as the tensor ``theta[l_1, ..., l_d]``, contract the last input, then the one before, ...:
  ``N (1 + 1/m_d + 1/(m_d m_(d-1)) + ...)`` multiply-adds (780 for the paper's 625 rules) and no
  ``N``-vector of firing strengths to build, store and read;
- ``w_a^T w_b = prod_j (sum_l mu_a,jl mu_b,jl)`` (:func:`basis_overlap`): 20 multiply-adds
  instead of 625.

Every sum here has a fixed order (one fused multiply-add per term, in the order of the index),
and the exponential is :func:`~fuzzyftc.fuzzy.exponential.exp_nonpositive`: a run in the vector
lanes of a batch (:mod:`fuzzyftc.fuzzy.lanes`) does the same operations per run, so it gives
the same bits.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numba
import numpy as np

from ..numba_internals import fused_multiply_add
from .exponential import exp_nonpositive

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

    The arrays are indexed rather than sliced so that the compiled loop creates no views. The
    exponentials run over whole rows of ``out``, which vectorises; the padding entries of ``out``
    (``l >= n_sets``) are overwritten with values nothing reads.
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
        for l in range(m):
            out[j, l] = shifted_exponent(out[j, l], d_min)
    for j in range(n_inputs):  # rows of the full padded width: a loop without a data-dependent count
        for l in range(out.shape[1]):
            out[j, l] = exp_nonpositive(out[j, l])
    for j in range(n_inputs):
        m = n_sets[system, j]
        total = 0.0
        for l in range(m):
            total += out[j, l]
        inverse_total = 1.0 / total
        for l in range(m):
            out[j, l] *= inverse_total


@numba.njit(cache=True, inline="always")
def shifted_exponent(d, d_min):
    """``-(d^2 - d_min^2) / 2``: the exponent of a set minus the largest one of its input, as a
    product so that it cannot be ``inf - inf``."""
    return -0.5 * (d - d_min) * (d + d_min)


@numba.njit(cache=True, inline="always")
def rule_products(memberships, count, n_sets, system, out):
    """The product t-norm over the first ``count`` inputs, ``out[k] = prod_(j < count) mu_j,l_j(k)``
    for the ``m_1 ... m_count`` combinations (first input fastest); ``count = 0`` gives ``[1]``.

    A chain of outer products expanded in place, input by input: block ``l`` of the next vector is
    the current one times ``mu_jl``; no integer division per rule.
    """
    out[0] = 1.0
    size = 1
    for j in range(count):
        m = n_sets[system, j]
        for l in range(m - 1, -1, -1):  # block 0 overwrites the old vector itself, so it goes last
            mu = memberships[j, l]
            # unsigned offsets: no negative-index wraparound, so the loop vectorises
            base = numba.uint64(l * size)
            for a in range(numba.uint64(size)):
                out[base + a] = out[a] * mu
        size *= m
    return size


@numba.njit(cache=True, inline="always")
def firing_strengths(memberships, n_inputs, n_sets, system, scratch, w):
    """Normalised firing strengths ``w`` (10) from per-input normalised memberships.

    Rule ``k`` enumerates the set indices ``(l_1, ..., l_d)`` with the *first* input varying
    fastest (Fortran order): ``k = l_1 + m_1 (l_2 + m_2 (l_3 + ...))``, so ``theta`` reshaped to
    ``(m_1, ..., m_d)`` in Fortran order is indexed by the sets. All inputs but the last expand in
    place in ``scratch`` (:func:`rule_products`); the last, which makes most of the products,
    writes ``w`` from ``scratch`` in long contiguous loops.
    """
    last = n_inputs - 1
    size = rule_products(memberships, last, n_sets, system, scratch)
    for l in range(n_sets[system, last]):
        mu = memberships[last, l]
        base = numba.uint64(l * size)
        for a in range(numba.uint64(size)):
            w[base + a] = scratch[a] * mu


@numba.njit(cache=True, inline="always")
def fuzzy_output(memberships, n_inputs, n_sets, system, theta, scratch):
    """``y = w^T theta`` (9), as the chain of contractions of the module docstring.

    ``memberships`` (d_max, m_max) from :func:`normalized_memberships`; ``theta`` (N,) in the
    rule order of :func:`firing_strengths`; ``scratch`` (N,) work. Every sum runs over its set
    index in order, one fused multiply-add per term.
    """
    size = theta.shape[0]
    if n_inputs == 1:
        return _contract_last(memberships, 0, n_sets[system, 0], theta, 0)
    # the last input, from theta into scratch[0:block]
    m = n_sets[system, n_inputs - 1]
    block = size // m
    _contract_block(memberships, n_inputs - 1, m, theta, 0, block, scratch, 0)
    source = 0
    for j in range(n_inputs - 2, 0, -1):  # inputs d-1 .. 2, within scratch
        m = n_sets[system, j]
        size = block
        block = size // m
        target = source + size
        _contract_block(memberships, j, m, scratch, source, block, scratch, target)
        source = target
    return _contract_last(memberships, 0, n_sets[system, 0], scratch, source)


@numba.njit(cache=True, inline="always")
def _contract_block(memberships, j, m, values, source, block, out, target):
    """``out[target + a] = sum_l mu_jl values[source + l block + a]`` for ``a < block``, the terms
    added in the order of ``l``: the first in a pass of its own, then up to four per pass over
    ``out`` (:func:`_add_terms`), so that the multiply-adds rather than the loads and stores of
    ``out`` bound the loop. Up to five sets per input take no loop around the passes (LLVM then
    keeps each pass as tight as when the count is known)."""
    src, size, dst = numba.uint64(source), numba.uint64(block), numba.uint64(target)
    mu = memberships[j, 0]
    for a in range(size):
        out[dst + a] = mu * values[src + a]
    if m > 1:
        _add_terms(memberships, j, 1, min(4, m - 1), values, src, size, out, dst)
    first = 5
    while first < m:
        count = min(4, m - first)
        _add_terms(memberships, j, first, count, values, src, size, out, dst)
        first += count


@numba.njit(cache=True, inline="always")
def _add_terms(memberships, j, first, count, values, source, block, out, target):
    """Adds the terms ``l = first .. first + count - 1`` (``count <= 4``) of :func:`_contract_block`.

    The set indices are clamped to the array (a no-op where they are read) so that the C
    translator (:mod:`fuzzyftc.export.translate`), which checks constant indices also in the
    branches it cannot rule out, accepts every branch."""
    last = memberships.shape[1] - 1
    l1, l2, l3 = min(first + 1, last), min(first + 2, last), min(first + 3, last)
    o0 = source + numba.uint64(first) * block
    o1, o2, o3 = o0 + block, o0 + 2 * block, o0 + 3 * block
    if count == 1:
        c0 = memberships[j, first]
        for a in range(block):
            out[target + a] = fused_multiply_add(c0, values[o0 + a], out[target + a])
    elif count == 2:
        c0, c1 = memberships[j, first], memberships[j, l1]
        for a in range(block):
            t = fused_multiply_add(c0, values[o0 + a], out[target + a])
            out[target + a] = fused_multiply_add(c1, values[o1 + a], t)
    elif count == 3:
        c0, c1, c2 = memberships[j, first], memberships[j, l1], memberships[j, l2]
        for a in range(block):
            t = fused_multiply_add(c0, values[o0 + a], out[target + a])
            t = fused_multiply_add(c1, values[o1 + a], t)
            out[target + a] = fused_multiply_add(c2, values[o2 + a], t)
    else:
        c0, c1 = memberships[j, first], memberships[j, l1]
        c2, c3 = memberships[j, l2], memberships[j, l3]
        for a in range(block):
            t = fused_multiply_add(c0, values[o0 + a], out[target + a])
            t = fused_multiply_add(c1, values[o1 + a], t)
            t = fused_multiply_add(c2, values[o2 + a], t)
            out[target + a] = fused_multiply_add(c3, values[o3 + a], t)


@numba.njit(cache=True, inline="always")
def _contract_last(memberships, j, m, values, source):
    """``sum_l mu_jl values[source + l]``: the first input's contraction, the output (9)."""
    total = memberships[j, 0] * values[source]
    for l in range(1, m):
        total = fused_multiply_add(memberships[j, l], values[source + l], total)
    return total


@numba.njit(cache=True, inline="always")
def basis_overlap(mu_a, mu_b, n_inputs, n_sets, system):
    """``w_a^T w_b`` of two bases of the same system from their memberships (d_max, m_max):
    ``prod_j sum_l mu_a,jl mu_b,jl``, since the firing strengths are outer products."""
    total = 1.0
    for j in range(n_inputs):
        dot = mu_a[j, 0] * mu_b[j, 0]
        for l in range(1, n_sets[system, j]):
            dot = fused_multiply_add(mu_a[j, l], mu_b[j, l], dot)
        total *= dot
    return total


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
        w = np.empty(self.n_rules)
        firing_strengths(self.memberships(z), self.n_inputs, self.n_sets[None, :], 0, np.empty(self.n_rules), w)
        return w

    def memberships(self, z) -> np.ndarray:
        """Per-input normalised memberships ``(d, m_max)`` (:func:`normalized_memberships`)."""
        z = np.ascontiguousarray(z, dtype=np.float64)
        if z.shape != (self.n_inputs,):
            raise ValueError(f"expected {self.n_inputs} inputs, got shape {z.shape}")
        c, s = self.padded()
        mem = np.zeros_like(c)
        n_sets = self.n_sets[None, :]
        lower, upper = np.empty((1, self.n_inputs)), np.empty((1, self.n_inputs))
        clip_bounds(c[None], s[None], n_sets, lower, upper)
        normalized_memberships(z, self.n_inputs, c[None], 1.0 / s[None], n_sets, lower, upper, 0, mem)
        return mem

    def output(self, z, theta) -> float:
        """``w(z)^T theta`` (9) as the compiled loop computes it (:func:`fuzzy_output`)."""
        theta = np.ascontiguousarray(theta, dtype=np.float64)
        if theta.shape != (self.n_rules,):
            raise ValueError(f"expected {self.n_rules} rule conclusions, got shape {theta.shape}")
        return float(
            fuzzy_output(self.memberships(z), self.n_inputs, self.n_sets[None, :], 0, theta, np.empty(self.n_rules))
        )

    def overlap(self, z_a, z_b) -> float:
        """``w(z_a)^T w(z_b)`` as the compiled loop computes it (:func:`basis_overlap`)."""
        return float(
            basis_overlap(self.memberships(z_a), self.memberships(z_b), self.n_inputs, self.n_sets[None, :], 0)
        )

    def evaluate_direct(self, z) -> np.ndarray:
        """Eq. (10) literally: all rule products, then divide by their sum (a test oracle)."""
        grids = np.meshgrid(
            *[
                np.exp(-0.5 * ((z[j] - np.asarray(c)) / np.asarray(s)) ** 2)
                for j, (c, s) in enumerate(zip(self.centers, self.widths))
            ],
            indexing="ij",
        )
        mu = np.prod(np.stack(grids), axis=0).ravel(order="F")  # first input fastest, as the kernel
        return mu / mu.sum()

"""The fuzzy arithmetic of several runs at once, the runs in the vector lanes.

A batch of runs that share a fuzzy layout (:mod:`fuzzyftc.simulation.lanes`) keeps every fuzzy
array with the run as its last, contiguous axis (``L`` runs): memberships ``(4, d, m, L)``,
products ``(4, P, L)``, ``theta`` ``(q, N, L)``, ``L =`` :data:`LANES` (a group of fewer runs is
padded with copies of its last run, whose results are dropped). Every loop below has the run loop innermost, a
loop of fixed length without branches, which LLVM vectorises; the short loops over sets and
inputs, whose overhead dominated one run's fuzzy work (docs/performance.md), become the outer
loops and are paid once for all ``L`` runs.

Per run, every function does exactly the operations of its one-run counterpart in
:mod:`fuzzyftc.fuzzy.basis` and :mod:`fuzzyftc.fuzzy.adaptive`, in the same order, with the same
exponential (:func:`~fuzzyftc.fuzzy.exponential.exp_nonpositive`) and explicit fused
multiply-adds; the kernel is compiled without fast-math, so a run in the lanes gives the same
bits as the run alone (``tests/test_batch.py``). Only the paper's shape is supported: one basis
shared by every subsystem (``ap.shared``), no projection of ``theta``, RK4 (continuous mode).
"""

from __future__ import annotations

import math
from typing import NamedTuple

import numba
import numpy as np

from ..numba_internals import fused_multiply_add, lane_view
from .adaptive import NO_LEAKAGE, adapted_output, step_weights
from .basis import shifted_exponent
from .exponential import exp_nonpositive

#: runs in a group: 8 float64 fill a 512-bit register, two 256-bit ones. A constant, so that every
#: run loop has a trip count LLVM knows (with a count known only at run time it vectorises for
#: 16 or more iterations and runs 8 in its scalar remainder: measured 3x slower than one run)
LANES = 8


class FuzzyLanes(NamedTuple):
    """The shared basis and ``theta`` of ``L`` runs, the run last (see the module docstring)."""

    sources: np.ndarray  # (d,) int: state index of each fuzzy input (the same in every run)
    n_sets: np.ndarray  # (d,) int
    centers: np.ndarray  # (d, m, L)
    inverse_widths: np.ndarray  # (d, m, L)
    lower: np.ndarray  # (d, L) clip bounds of the inputs
    upper: np.ndarray  # (d, L)
    theta: np.ndarray  # (q, N, L)
    inputs: np.ndarray  # (d, L) work: the fuzzy inputs at the stage
    memberships: np.ndarray  # (4, d, m, L): normalised memberships at each stage
    products: np.ndarray  # (4, P, L): product t-norm of all inputs but the last (P = N / m_last)
    scratch: np.ndarray  # (N, L) work of the contractions
    clipped: np.ndarray  # (L,) work
    smallest: np.ndarray  # (L,) work
    output: np.ndarray  # (L,) work: a contraction's result
    coefficients: np.ndarray  # (4, L) work: c_j mu_j,last,l of the step
    step: np.ndarray  # (4, L) work: c_j of the step
    scale: np.ndarray  # (L,) work: the factor of theta_k in the step


def pack_lanes(approximators) -> FuzzyLanes:
    """:class:`FuzzyLanes` from the :class:`~fuzzyftc.fuzzy.adaptive.FuzzyApproximator` of each of
    :data:`LANES` runs (shared basis, the same layout in every run)."""
    lanes = len(approximators)
    if lanes != LANES:
        raise ValueError(f"pack_lanes: {lanes} runs, the loops are written for {LANES} (pad the group)")
    first = approximators[0]
    d = int(first.n_inputs[0])
    n_rules = first.theta.shape[1]
    m = first.centers.shape[2]
    block = n_rules // int(first.n_sets[0, d - 1])
    q = first.theta.shape[0]

    def last_axis(field):
        return np.ascontiguousarray(np.stack([getattr(a, field)[0] for a in approximators], axis=-1))

    return FuzzyLanes(
        sources=np.ascontiguousarray(first.sources[0, :d]),
        n_sets=np.ascontiguousarray(first.n_sets[0, :d]),
        centers=last_axis("centers")[:d].copy(),
        inverse_widths=last_axis("inverse_widths")[:d].copy(),
        lower=last_axis("lower")[:d].copy(),
        upper=last_axis("upper")[:d].copy(),
        theta=np.ascontiguousarray(np.stack([a.theta for a in approximators], axis=-1)).reshape(q, n_rules, lanes),
        inputs=np.zeros((d, lanes)),
        memberships=np.zeros((4, d, m, lanes)),
        products=np.zeros((4, block, lanes)),
        scratch=np.zeros((n_rules, lanes)),
        clipped=np.zeros(lanes),
        smallest=np.zeros(lanes),
        output=np.zeros(lanes),
        coefficients=np.zeros((4, lanes)),
        step=np.zeros((4, lanes)),
        scale=np.zeros(lanes),
    )


# Eight lanes as a tuple: every lane's load is issued before any store, so that LLVM's SLP
# vectoriser may pack them without proving that the arrays do not overlap.
@numba.njit(cache=True, inline="always")
def _row(a, i):
    return (a[i, 0], a[i, 1], a[i, 2], a[i, 3], a[i, 4], a[i, 5], a[i, 6], a[i, 7])


@numba.njit(cache=True, inline="always")
def _row3(a, j, l):
    return (a[j, l, 0], a[j, l, 1], a[j, l, 2], a[j, l, 3], a[j, l, 4], a[j, l, 5], a[j, l, 6], a[j, l, 7])


@numba.njit(cache=True, inline="always")
def _put(a, i, t):
    a[i, 0], a[i, 1], a[i, 2], a[i, 3], a[i, 4], a[i, 5], a[i, 6], a[i, 7] = t


@numba.njit(cache=True, inline="always")
def _mul8(c, x):
    return (c[0] * x[0], c[1] * x[1], c[2] * x[2], c[3] * x[3], c[4] * x[4], c[5] * x[5], c[6] * x[6], c[7] * x[7])


@numba.njit(cache=True, inline="always")
def _fma8(c, x, y):
    f = fused_multiply_add
    return (
        f(c[0], x[0], y[0]),
        f(c[1], x[1], y[1]),
        f(c[2], x[2], y[2]),
        f(c[3], x[3], y[3]),
        f(c[4], x[4], y[4]),
        f(c[5], x[5], y[5]),
        f(c[6], x[6], y[6]),
        f(c[7], x[7], y[7]),
    )


@numba.njit(cache=True, inline="always")
def lanes_memberships(fl, stage):
    """:func:`~fuzzyftc.fuzzy.basis.normalized_memberships` of every run, into ``memberships[stage]``."""
    mu = fl.memberships[stage]
    d = fl.n_sets.shape[0]
    for j in range(d):
        m = fl.n_sets[j]
        for v in range(LANES):
            fl.clipped[v] = min(max(fl.inputs[j, v], fl.lower[j, v]), fl.upper[j, v])
            fl.smallest[v] = math.inf
        for l in range(m):
            for v in range(LANES):
                distance = abs((fl.clipped[v] - fl.centers[j, l, v]) * fl.inverse_widths[j, l, v])
                mu[j, l, v] = distance
                if distance < fl.smallest[v]:
                    fl.smallest[v] = distance
        for l in range(m):
            for v in range(LANES):
                mu[j, l, v] = shifted_exponent(mu[j, l, v], fl.smallest[v])
    for j in range(d):
        for l in range(mu.shape[1]):
            for v in range(LANES):
                mu[j, l, v] = exp_nonpositive(mu[j, l, v])
    for j in range(d):
        m = fl.n_sets[j]
        for v in range(LANES):
            fl.output[v] = 0.0
        for l in range(m):
            for v in range(LANES):
                fl.output[v] += mu[j, l, v]
        for v in range(LANES):
            fl.output[v] = 1.0 / fl.output[v]
        for l in range(m):
            for v in range(LANES):
                mu[j, l, v] *= fl.output[v]


@numba.njit(cache=True, inline="always")
def lanes_rule_products(fl, stage):
    """:func:`~fuzzyftc.fuzzy.basis.rule_products` of all inputs but the last, every run."""
    out = fl.products[stage]
    mu = fl.memberships[stage]
    for v in range(LANES):
        out[0, v] = 1.0
    size = 1
    for j in range(fl.n_sets.shape[0] - 1):
        m = fl.n_sets[j]
        for l in range(m - 1, -1, -1):  # block 0 overwrites the old vector itself, so it goes last
            base = numba.uint64(l * size)
            c = _row3(mu, j, l)
            for a in range(numba.uint64(size)):
                _put(out, base + a, _mul8(_row(out, a), c))
        size *= m


@numba.njit(cache=True, inline="always")
def _lanes_contract_block(mu, j, m, values, source, block, out, target):
    """:func:`~fuzzyftc.fuzzy.basis._contract_block` of every run: the terms in the order of ``l``."""
    c = _row3(mu, j, 0)
    for a in range(block):
        _put(out, target + a, _mul8(c, _row(values, source + a)))
    for l in range(1, m):
        offset = source + l * block
        c = _row3(mu, j, l)
        for a in range(block):
            _put(out, target + a, _fma8(c, _row(values, offset + a), _row(out, target + a)))


@numba.njit(cache=True, inline="always")
def lanes_fuzzy_output(fl, stage, i):
    """``w^T theta_i`` (9) of every run into ``output``: :func:`~fuzzyftc.fuzzy.basis.fuzzy_output`."""
    mu = fl.memberships[stage]
    theta = fl.theta[i]
    d = fl.n_sets.shape[0]
    values = theta
    source = 0
    if d > 1:
        size = theta.shape[0]
        m = fl.n_sets[d - 1]
        block = size // m
        _lanes_contract_block(mu, d - 1, m, theta, 0, block, fl.scratch, 0)
        for j in range(d - 2, 0, -1):
            m = fl.n_sets[j]
            size = block
            block = size // m
            target = source + size
            _lanes_contract_block(mu, j, m, fl.scratch, source, block, fl.scratch, target)
            source = target
        values = fl.scratch
    for v in range(LANES):
        fl.output[v] = mu[0, 0, v] * values[source, v]
    for l in range(1, fl.n_sets[0]):
        for v in range(LANES):
            fl.output[v] = fused_multiply_add(mu[0, l, v], values[source + l, v], fl.output[v])


@numba.njit(cache=True, inline="always")
def lanes_overlaps(fl, approximators, stage, leakage):
    """``w_stage^T w_j`` of every run (:func:`~fuzzyftc.fuzzy.basis.basis_overlap`), written into
    each run's ``overlap[stage, j, 0]`` (``approximators``: the runs' structures, run first)."""
    first = stage - 1 if leakage == NO_LEAKAGE else 0
    a, d = fl.memberships[stage], fl.n_sets.shape[0]
    for j_stage in range(max(first, 0), stage):
        b = fl.memberships[j_stage]
        for v in range(LANES):
            fl.output[v] = 1.0
        for j in range(d):
            for v in range(LANES):
                fl.smallest[v] = a[j, 0, v] * b[j, 0, v]  # the dot product of input j
            for l in range(1, fl.n_sets[j]):
                for v in range(LANES):
                    fl.smallest[v] = fused_multiply_add(a[j, l, v], b[j, l, v], fl.smallest[v])
            for v in range(LANES):
                fl.output[v] *= fl.smallest[v]
        for v in range(LANES):
            approximators.overlap[v, stage, j_stage, 0] = fl.output[v]


@numba.njit(cache=True, inline="always")
def lanes_stage(fl, approximators, stage):
    """Everything of the fuzzy systems at a stage, every run: memberships from ``inputs``,
    products, overlaps, and ``w^T theta_k`` of each subsystem into each run's ``outputs``."""
    lanes_memberships(fl, stage)
    lanes_rule_products(fl, stage)
    lanes_overlaps(fl, approximators, stage, approximators.leakage[0])
    for i in range(fl.theta.shape[0]):
        lanes_fuzzy_output(fl, stage, i)
        for v in range(LANES):
            approximators.outputs[v, i] = fl.output[v]


@numba.njit(cache=True, inline="always")
def lanes_approximator_output(ap, i, stage, h, z, uf, s):
    """What :func:`~fuzzyftc.fuzzy.adaptive.approximator_output` returns for one run in the lanes,
    from the ``w^T theta_k`` that :func:`lanes_stage` left in its ``outputs``."""
    return adapted_output(ap, i, 0, stage, h, s, ap.outputs[i])


@numba.njit(cache=True, inline="always")
def lanes_advance(fl, approximators, weights):
    """``theta`` of every run one step on (RK4): :func:`~fuzzyftc.fuzzy.adaptive.approximator_advance`."""
    q, n_rules = fl.theta.shape[0], fl.theta.shape[1]
    last = fl.n_sets.shape[0] - 1
    block = numba.uint64(n_rules // fl.n_sets[last])
    for i in range(q):
        for v in range(LANES):
            ap = lane_view(approximators, v)
            fl.scale[v] = step_weights(ap, i, weights, ap.step)
            for m in range(4):
                fl.step[m, v] = ap.step[m]
        theta = fl.theta[i]
        p0, p1, p2, p3 = fl.products[0], fl.products[1], fl.products[2], fl.products[3]
        for l in range(fl.n_sets[last]):
            for m in range(4):
                for v in range(LANES):
                    fl.coefficients[m, v] = fl.step[m, v] * fl.memberships[m, last, l, v]
            k0, k1, k2, k3 = (
                _row(fl.coefficients, 0),
                _row(fl.coefficients, 1),
                _row(fl.coefficients, 2),
                _row(fl.coefficients, 3),
            )
            scale = (
                fl.scale[0],
                fl.scale[1],
                fl.scale[2],
                fl.scale[3],
                fl.scale[4],
                fl.scale[5],
                fl.scale[6],
                fl.scale[7],
            )
            base = numba.uint64(l) * block
            for a in range(block):
                t = _mul8(k0, _row(p0, a))
                t = _fma8(k1, _row(p1, a), t)
                t = _fma8(k2, _row(p2, a), t)
                t = _fma8(k3, _row(p3, a), t)
                _put(theta, base + a, _fma8(scale, _row(theta, base + a), t))

"""The adaptive fuzzy approximator ``w_i(x)^T theta_i`` (9), (11), (13) with the adaptation (16), as
the two fuzzy controllers (``daffttc``, ``adaptive-fuzzy``) use it inside the compiled loop.

Per subsystem ``i``, with ``s_i = e_i^T P_i B_i``::

    theta_i' = a_i w_i(x) - b_i theta_i,     a_i = gamma s_i,    b_i = 0                  (16)

and the robust options of the adaptive law (Ioannou and Sun, *Robust Adaptive Control*, 1996,
ch. 8), all off by default:

- leakage ``"sigma"`` (sigma-modification, Ioannou and Kokotovic 1983): ``b_i = leakage_gain``;
- leakage ``"e"`` (e-modification, Narendra and Annaswamy, IEEE TAC 32(2), 1987):
  ``b_i = gamma leakage_gain |s_i|``;
- ``dead_zone``: ``a_i = b_i = 0`` while ``|s_i| < dead_zone`` (Peterson and Narendra, IEEE TAC
  27(6), 1982): no adaptation on errors the noise alone can cause;
- ``theta_radius``: after every step ``theta_i <- theta_i min(1, R / ||theta_i||)``, the
  discrete-time projection onto the ball ``||theta_i|| <= R`` (Goodwin and Sin, *Adaptive
  Filtering, Prediction and Control*, 1984, Sec. 3.6), so the bound holds at every sample.

Why ``theta`` has no RK4 stage state. The rate of ``theta`` is linear in ``theta`` with scalar
coefficients, so every RK4 stage state is ``theta^(m) = alpha_m theta_k + sum_(j<m) beta_mj w_j``
with scalars computed from the stages' ``a``, ``b`` and nodes ``h_m``::

    alpha_0 = 1,  alpha_m = 1 - h_m b_(m-1) alpha_(m-1)
    beta_m,(m-1) = h_m a_(m-1),   beta_mj = -h_m b_(m-1) beta_(m-1),j   (j < m - 1)

so a stage needs only ``w_m^T theta_k`` and the overlaps ``w_m^T w_j`` instead of forming,
storing and reading a second copy of ``theta`` (625 x 2 numbers in the paper's configuration) at
every stage, and the step is one weighted sum::

    theta_(k+1) = (1 - sum_m c_m b_m alpha_m) theta_k + sum_j (c_j a_j - sum_(m>j) c_m b_m beta_mj) w_j

with the RK4 weights ``c = dt/6 [1, 2, 2, 1]`` (or ``[dt, 0, 0, 0]``: forward Euler). Without
leakage ``b = 0``: ``alpha = 1``, only ``beta_m,(m-1)`` is non-zero and a stage needs a single
overlap ``w_m^T w_(m-1)``; this is the paper's law. With ``shared`` (every subsystem has the same
fuzzy inputs and sets, as in the paper) the memberships and the overlaps are computed once and
serve every subsystem.

No stage forms ``w`` itself (:mod:`fuzzyftc.fuzzy.basis`): ``w_m^T theta_k`` is a chain of
contractions with the stage's memberships, ``w_m^T w_j`` a product of per-input dot products, and
the step writes ``sum_j c_j w_j`` block by block, ``w_j = P_j (x) mu_j,last`` with ``P_j`` the
product t-norm of all inputs but the last (``N / m_last`` products per stage)::

    theta[a + B l] <- scale theta[a + B l] + sum_j (c_j mu_j,last,l) P_j[a]      (B = N / m_last)

in that order, one fused multiply-add per term. A batch of runs in the vector lanes does the same
operations per run (:mod:`fuzzyftc.fuzzy.lanes`).
"""

from __future__ import annotations

import functools
import json
import math
from typing import Literal, NamedTuple, get_args

import numba
import numpy as np

from ..numba_internals import fused_multiply_add
from ..plants import get_plant
from .basis import basis_overlap, clip_bounds, fuzzy_output, normalized_memberships, rule_products

Leakage = Literal["none", "sigma", "e"]
LEAKAGES = get_args(Leakage)
NO_LEAKAGE, SIGMA_MODIFICATION, E_MODIFICATION = range(3)
#: fuzzy input source of the subsystem's own filtered control ``u_fi`` (A4)
FILTERED_CONTROL = -1


class FuzzyApproximator(NamedTuple):
    """Basis, parameters and stage buffers of the adaptive fuzzy systems of all subsystems."""

    sources: np.ndarray  # (q, d) int: state index of each fuzzy input, or FILTERED_CONTROL
    n_inputs: np.ndarray  # (q,) int
    n_sets: np.ndarray  # (q, d) int
    centers: np.ndarray  # (q, d, m)
    inverse_widths: np.ndarray  # (q, d, m): 1 / width
    lower: np.ndarray  # (q, d): clip bounds of the inputs (fuzzy.basis.clip_bounds)
    upper: np.ndarray  # (q, d)
    shared: bool  # one basis serves every subsystem
    gamma: np.ndarray  # (q,) adaptation gain of (16)
    theta: np.ndarray  # (q, N) rule conclusions, eqs. (9), (16)
    memberships: np.ndarray  # (4, b, d, m): normalised memberships at each stage (b = 1 if shared else q)
    products: np.ndarray  # (4, b, N / m_last): P, the product t-norm of all inputs but the last
    rate: np.ndarray  # (4, q): s at each stage, 0 inside the dead zone (a = gamma rate)
    leak: np.ndarray  # (4, q): b at each stage
    alpha: np.ndarray  # (4, q)
    beta: np.ndarray  # (4, 4, q)
    overlap: np.ndarray  # (4, 4, b): w_m^T w_j, j < m
    inputs: np.ndarray  # (d,) work: the fuzzy inputs of one subsystem
    scratch: np.ndarray  # (N,) work of the contractions
    step: np.ndarray  # (4,) work: the weights of the w_j in the step
    outputs: np.ndarray  # (q,) work: w_i^T theta_i,k of the stage, for a run in the lanes (fuzzy.lanes)
    leakage: int  # NO_LEAKAGE, SIGMA_MODIFICATION, E_MODIFICATION
    leakage_gain: float
    theta_radius: float  # inf: no projection
    dead_zone: float


def fuzzy_layout(fuzzy, plant):
    """``(sources, n_inputs, n_sets, centers, widths)`` of every subsystem from the resolved
    ``[fuzzy]`` section, padded to common shapes, and the rule count ``N``."""
    sources = [plant.state_names.index(name) for name in fuzzy.states]
    centers = list(fuzzy.centers)
    widths = list(fuzzy.widths)
    if fuzzy.inputs == "state+filtered":  # A4: the subsystem's own filtered control u_fi
        sources.append(FILTERED_CONTROL)
        centers.append(fuzzy.filtered_centers)
        widths.append(fuzzy.filtered_widths)
    q, d = plant.q, len(sources)
    m_max = max(len(c) for c in centers)
    src = np.tile(np.asarray(sources, np.int64), (q, 1))
    n_inputs = np.full(q, d, np.int64)
    n_sets = np.tile(np.asarray([len(c) for c in centers], np.int64), (q, 1))
    c_arr = np.zeros((q, d, m_max))
    s_arr = np.ones((q, d, m_max))
    for j, (c, s) in enumerate(zip(centers, widths)):
        c_arr[:, j, : len(c)] = c
        s_arr[:, j, : len(s)] = s
    # one [fuzzy] layout for every subsystem: the same rule count, theta a (q, N) matrix
    return (src, n_inputs, n_sets, c_arr, s_arr), int(np.prod(n_sets[0]))


@functools.lru_cache(maxsize=256)
def _basis_arrays(fuzzy_json: str, plant_name: str):
    """The basis of a ``[fuzzy]`` section, which the loop only reads: memoised, as a batch packs
    the same section for every run (the arrays are shared by the runs, never written)."""
    fuzzy = FuzzyConfigView(json.loads(fuzzy_json))
    (sources, n_inputs, n_sets, centers, widths), n_rules = fuzzy_layout(fuzzy, get_plant(plant_name))
    lower, upper = np.zeros(n_sets.shape), np.zeros(n_sets.shape)
    clip_bounds(centers, widths, n_sets, lower, upper)
    return sources, n_inputs, n_sets, centers, 1.0 / widths, lower, upper, n_rules


class FuzzyConfigView:
    """Attribute access to a resolved ``[fuzzy]`` section's dump."""

    def __init__(self, values: dict):
        self.__dict__.update(values)


def pack_approximator(
    fuzzy,
    plant,
    gamma: float,
    theta0: float,
    leakage: str = "none",
    leakage_gain: float = 0.0,
    theta_radius: float | None = None,
    dead_zone: float = 0.0,
) -> FuzzyApproximator:
    """A fresh approximator (``theta = theta0``) for the resolved ``[fuzzy]`` section."""
    sources, n_inputs, n_sets, centers, inverse_widths, lower, upper, n_rules = _basis_arrays(
        fuzzy.model_dump_json(), plant.name
    )
    q, d = sources.shape
    # one basis serves every subsystem when all have the same inputs and sets (no u_fi input)
    shared = fuzzy.inputs == "state"
    b = 1 if shared else q
    return FuzzyApproximator(
        sources=sources,
        n_inputs=n_inputs,
        n_sets=n_sets,
        centers=centers,
        inverse_widths=inverse_widths,
        lower=lower,
        upper=upper,
        shared=bool(shared),
        gamma=np.full(q, float(gamma)),
        theta=np.full((q, n_rules), float(theta0)),
        memberships=np.zeros((4, b, d, centers.shape[2])),
        products=np.zeros((4, b, n_rules // int(n_sets[0, d - 1]))),
        rate=np.zeros((4, q)),
        leak=np.zeros((4, q)),
        alpha=np.ones((4, q)),
        beta=np.zeros((4, 4, q)),
        overlap=np.zeros((4, 4, b)),
        inputs=np.zeros(d),
        scratch=np.zeros(n_rules),
        step=np.zeros(4),
        outputs=np.zeros(q),
        leakage=LEAKAGES.index(leakage),
        leakage_gain=float(leakage_gain),
        theta_radius=math.inf if theta_radius is None else float(theta_radius),
        dead_zone=float(dead_zone),
    )


@numba.njit(cache=True, inline="always")
def approximator_output(ap, i, stage, h, z, uf, s):
    """``w_i^T theta_i`` at RK4 stage ``stage`` (node ``h``): eq. (9) at the stage state of
    ``theta``; records what the rate (16) of ``theta`` needs at this stage."""
    b = 0 if ap.shared else i
    own_basis = i == 0 or not ap.shared
    if own_basis:
        d = ap.n_inputs[i]
        for j in range(d):  # fuzzy inputs: measured states, or the filtered control u_fi (A4)
            src = ap.sources[i, j]
            ap.inputs[j] = z[src] if src >= 0 else uf[i]
        memberships = ap.memberships[stage, b]
        normalized_memberships(
            ap.inputs, d, ap.centers, ap.inverse_widths, ap.n_sets, ap.lower, ap.upper, i, memberships
        )  # eq. (10), per input
        rule_products(memberships, d - 1, ap.n_sets, i, ap.products[stage, b])
        stage_overlaps(ap, i, b, stage)
    w_theta = fuzzy_output(ap.memberships[stage, b], ap.n_inputs[i], ap.n_sets, i, ap.theta[i], ap.scratch)
    return adapted_output(ap, i, b, stage, h, s, w_theta)


@numba.njit(cache=True, inline="always")
def stage_overlaps(ap, i, b, stage):
    """``w_stage^T w_j`` for the earlier stages ``j`` the stage state of ``theta`` needs: the one
    before without leakage, all of them with it."""
    first = stage - 1 if ap.leakage == NO_LEAKAGE else 0
    for j in range(max(first, 0), stage):
        ap.overlap[stage, j, b] = basis_overlap(
            ap.memberships[stage, b], ap.memberships[j, b], ap.n_inputs[i], ap.n_sets, i
        )


@numba.njit(cache=True, inline="always")
def adapted_output(ap, i, b, stage, h, s, w_theta):
    """``w_stage^T theta_i^(stage)`` from ``w_stage^T theta_k`` (``w_theta``) and the overlaps (the
    stage algebra of the module docstring); records the stage's ``a = gamma s`` and ``b``."""
    inside = abs(s) < ap.dead_zone
    fuzzy_output = w_theta
    if ap.leakage == NO_LEAKAGE:
        if stage > 0:  # the RK4 stage increment of theta, h gamma s_(stage-1) w_(stage-1)
            fuzzy_output += h * ap.gamma[i] * ap.rate[stage - 1, i] * ap.overlap[stage, stage - 1, b]
    else:
        if stage == 0:
            ap.alpha[0, i] = 1.0
        else:
            hb = h * ap.leak[stage - 1, i]
            ap.alpha[stage, i] = 1.0 - hb * ap.alpha[stage - 1, i]
            for j in range(stage - 1):
                ap.beta[stage, j, i] = -hb * ap.beta[stage - 1, j, i]
            ap.beta[stage, stage - 1, i] = h * ap.gamma[i] * ap.rate[stage - 1, i]
        fuzzy_output *= ap.alpha[stage, i]
        for j in range(stage):
            fuzzy_output += ap.beta[stage, j, i] * ap.overlap[stage, j, b]
        if inside:
            ap.leak[stage, i] = 0.0
        elif ap.leakage == SIGMA_MODIFICATION:
            ap.leak[stage, i] = ap.leakage_gain
        else:
            ap.leak[stage, i] = ap.gamma[i] * ap.leakage_gain * abs(s)
    ap.rate[stage, i] = 0.0 if inside else s
    return fuzzy_output


@numba.njit(cache=True, inline="always")
def step_weights(ap, i, weights, c):
    """The step of ``theta_i`` (module docstring): writes the weights ``c_j`` of the ``w_j`` into
    ``c`` (4,) and returns the factor ``scale`` of ``theta_k`` (1 without leakage)."""
    g = ap.gamma[i]
    if ap.leakage == NO_LEAKAGE:
        for m in range(4):
            c[m] = g * weights[m] * ap.rate[m, i]
        return 1.0
    scale = 1.0
    for m in range(4):
        c[m] = 0.0
    for m in range(4):
        if weights[m] == 0.0:
            continue  # stages that were not evaluated (Euler) hold stale buffers
        cb = weights[m] * ap.leak[m, i]
        scale -= cb * ap.alpha[m, i]
        c[m] += weights[m] * g * ap.rate[m, i]
        for j in range(m):
            c[j] -= cb * ap.beta[m, j, i]
    return scale


@numba.njit(cache=True, inline="always")
def approximator_advance(ap, weights):
    """``theta`` one step on: eq. (16) by RK4 or forward Euler (``weights``), then the projection."""
    q = ap.theta.shape[0]
    n_rules = ap.theta.shape[1]
    stages = 1 if weights[1] == 0.0 else 4
    for i in range(q):
        b = 0 if ap.shared else i
        theta = ap.theta[i]
        scale = step_weights(ap, i, weights, ap.step)
        last = ap.n_inputs[i] - 1
        block = numba.uint64(n_rules // ap.n_sets[i, last])
        p0, p1, p2, p3 = ap.products[0, b], ap.products[1, b], ap.products[2, b], ap.products[3, b]
        for l in range(ap.n_sets[i, last]):
            k0 = ap.step[0] * ap.memberships[0, b, last, l]
            base = numba.uint64(l) * block
            if stages == 1:
                for a in range(block):
                    theta[base + a] = fused_multiply_add(scale, theta[base + a], k0 * p0[a])
            else:
                k1 = ap.step[1] * ap.memberships[1, b, last, l]
                k2 = ap.step[2] * ap.memberships[2, b, last, l]
                k3 = ap.step[3] * ap.memberships[3, b, last, l]
                for a in range(block):
                    t = k0 * p0[a]
                    t = fused_multiply_add(k1, p1[a], t)
                    t = fused_multiply_add(k2, p2[a], t)
                    t = fused_multiply_add(k3, p3[a], t)
                    theta[base + a] = fused_multiply_add(scale, theta[base + a], t)
        if ap.theta_radius < math.inf:
            norm = theta_norm(ap, i)
            if norm > ap.theta_radius:
                shrink = ap.theta_radius / norm
                for r in range(n_rules):
                    theta[r] *= shrink


@numba.njit(cache=True, inline="always")
def theta_norm(ap, i):
    """``||theta_i||`` (:func:`euclidean_norm`)."""
    return euclidean_norm(ap.theta[i])


@numba.njit(cache=True, inline="always")
def euclidean_norm(values):
    """``sqrt(sum values^2)`` in a fixed order: eight partial sums over the indices ``r mod 8``
    (each in index order, a fused multiply-add per term), added pairwise. Eight independent chains
    keep the multiply-adds from waiting on each other, and a run in the vector lanes sums in the
    same order."""
    n = values.shape[0]
    s0 = s1 = s2 = s3 = s4 = s5 = s6 = s7 = 0.0
    full = n - n % 8
    for r in range(0, full, 8):
        s0 = fused_multiply_add(values[r], values[r], s0)
        s1 = fused_multiply_add(values[r + 1], values[r + 1], s1)
        s2 = fused_multiply_add(values[r + 2], values[r + 2], s2)
        s3 = fused_multiply_add(values[r + 3], values[r + 3], s3)
        s4 = fused_multiply_add(values[r + 4], values[r + 4], s4)
        s5 = fused_multiply_add(values[r + 5], values[r + 5], s5)
        s6 = fused_multiply_add(values[r + 6], values[r + 6], s6)
        s7 = fused_multiply_add(values[r + 7], values[r + 7], s7)
    for r in range(full, n):
        s0 = fused_multiply_add(values[r], values[r], s0)
    return math.sqrt(((s0 + s1) + (s2 + s3)) + ((s4 + s5) + (s6 + s7)))

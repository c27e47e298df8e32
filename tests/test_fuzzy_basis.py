"""The zero-order Takagi-Sugeno basis, eqs. (9)-(10), against closed forms and eq. (10) literally.

``FuzzyBasis.evaluate`` is the production path (per-input shifted softmax, compiled);
``FuzzyBasis.evaluate_direct`` is eq. (10) written out (all rule products, divided by their sum)
and serves as the oracle inside the universe of discourse. Outside it, where the literal formula
is 0/0, the basis must stay finite, non-negative and sum to 1 (SPEC 5).
"""

import math
import zlib

import numpy as np
import pytest

from fuzzyftc.fuzzy.basis import FuzzyBasis, gaussian_membership

PAPER_CENTERS = (-3.5, -1.5, 0.0, 1.5, 3.5)
PAPER_WIDTH = 1.6


def paper_basis() -> FuzzyBasis:
    """Section 4: 4 inputs (x11, x12, x21, x22), 5 Gaussian sets each, 625 rules."""
    return FuzzyBasis((PAPER_CENTERS,) * 4, ((PAPER_WIDTH,) * 5,) * 4)


# --------------------------------------------------------------------------------------------
# Gaussian membership
# --------------------------------------------------------------------------------------------

@pytest.mark.parametrize("z, c, s", [
    (0.0, 0.0, 1.6),
    (0.3, -1.5, 1.6),
    (-2.7, 3.5, 1.6),
    (1.0, 1.0, 0.1),
    (5.0, 0.0, 2.0),
    (-0.25, 0.5, 0.75),
    (10.0, -3.5, 1.6),
    (1e-3, 0.0, 1e-2),
])
def test_gaussian_membership_closed_form(z, c, s):
    expected = math.exp(-0.5 * ((z - c) / s) ** 2)
    got = gaussian_membership(z, c, s)
    assert abs(got - expected) <= 1e-15 * expected


def test_gaussian_membership_shape():
    # value 1 at the centre, exp(-1/2) one width away, symmetric
    assert gaussian_membership(1.5, 1.5, 1.6) == 1.0
    assert abs(gaussian_membership(1.5 + 1.6, 1.5, 1.6) - math.exp(-0.5)) <= 1e-15
    assert gaussian_membership(0.7, 0.0, 1.3) == gaussian_membership(-0.7, 0.0, 1.3)


# --------------------------------------------------------------------------------------------
# evaluate vs eq. (10) literally
# --------------------------------------------------------------------------------------------

LAYOUTS = {
    "1 input, 3 sets": ((( -1.0, 0.0, 2.0),), ((0.5, 1.0, 0.8),)),
    "2 inputs, 2x4 sets": (((-1.0, 1.0), (-3.0, -1.0, 1.0, 3.0)),
                           ((0.7, 0.9), (1.2, 1.0, 1.1, 1.3))),
    "3 inputs, 3x1x5 sets": (((-2.0, 0.0, 2.0), (0.5,), PAPER_CENTERS),
                             ((1.0, 1.0, 1.0), (2.0,), (PAPER_WIDTH,) * 5)),
    "4 inputs, 2x3x4x5 sets": (((-1.0, 1.0), (-2.0, 0.0, 2.0), (-3.0, -1.0, 1.0, 3.0), PAPER_CENTERS),
                               ((0.6, 0.6), (1.0, 0.9, 1.1), (1.5, 1.5, 1.5, 1.5), (PAPER_WIDTH,) * 5)),
    "paper 4x5 (625 rules)": ((PAPER_CENTERS,) * 4, ((PAPER_WIDTH,) * 5,) * 4),
}


@pytest.mark.parametrize("name", list(LAYOUTS))
def test_evaluate_matches_eq10(name):
    centers, widths = LAYOUTS[name]
    basis = FuzzyBasis(centers, widths)
    assert basis.n_rules == int(np.prod([len(c) for c in centers]))
    rng = np.random.default_rng(zlib.crc32(name.encode()))
    lo = np.array([min(c) - 1.0 for c in centers])
    hi = np.array([max(c) + 1.0 for c in centers])
    for _ in range(50):
        z = rng.uniform(lo, hi)
        w = basis.evaluate(z)
        w_direct = basis.evaluate_direct(z)
        assert w.shape == (basis.n_rules,)
        np.testing.assert_allclose(w, w_direct, rtol=1e-12, atol=1e-15)
        assert abs(w.sum() - 1.0) <= 1e-12


def test_paper_layout_has_625_rules():
    basis = paper_basis()
    assert basis.n_inputs == 4
    assert basis.n_rules == 625
    w = basis.evaluate(np.array([np.pi / 6, 0.0, np.pi / 6, 0.0]))
    assert w.shape == (625,)


def test_paper_layout_against_memberships_written_out():
    """w_k = prod_j mu_j,l_j / sum over all 625 rules, with math.exp; rule k = l1 + 5 l2 + 25 l3 + 125 l4."""
    import itertools

    basis = paper_basis()
    z = np.array([0.4, -1.1, 2.2, -0.05])
    mu = [[math.exp(-0.5 * ((z[j] - c) / PAPER_WIDTH) ** 2) for c in PAPER_CENTERS] for j in range(4)]
    # itertools.product varies its last element fastest; reversed, the first input is fastest
    products = [math.prod(mu[j][l] for j, l in enumerate(reversed(idx)))
                for idx in itertools.product(range(5), repeat=4)]
    expected = np.array(products) / math.fsum(products)
    np.testing.assert_allclose(basis.evaluate(z), expected, rtol=1e-12, atol=1e-15)


# --------------------------------------------------------------------------------------------
# far outside the universe of discourse (SPEC 5)
# --------------------------------------------------------------------------------------------

FAR_INPUTS = [
    [1e3, 0.0, 0.0, 0.0],
    [1e8, 1e8, 1e8, 1e8],
    [1e200, -1e200, 1e200, -1e200],
    [-1e300, -1e300, -1e300, -1e300],
    [1e3, -0.7, 1e200, 2.0],
    [-1e300, 1e8, 0.3, -1e3],
    [1.7976931348623157e308, -1.7976931348623157e308, 5e-324, -50.0],
    [40.0, -40.0, 1e16, -1e17],
]


@pytest.mark.parametrize("z", FAR_INPUTS, ids=[str(i) for i in range(len(FAR_INPUTS))])
def test_far_inputs_partition_of_unity(z):
    basis = paper_basis()
    z = np.array(z, dtype=float)
    w = basis.evaluate(z)
    assert np.all(np.isfinite(w))
    assert np.all(w >= 0.0)
    assert abs(w.sum() - 1.0) <= 1e-12


@pytest.mark.parametrize("z", [[1e3, 0, 0, 0], [1e8] * 4, [1e200] * 4, [-1e300] * 4],
                         ids=["1e3", "1e8", "1e200", "-1e300"])
def test_eq10_literally_is_nan_far_outside(z):
    """The reason the production path exists: eq. (10) literally is 0/0 out there."""
    with np.errstate(invalid="ignore", over="ignore"):
        w_direct = paper_basis().evaluate_direct(np.array(z, dtype=float))
    assert np.all(np.isnan(w_direct))
    assert np.all(np.isfinite(paper_basis().evaluate(np.array(z, dtype=float))))


def test_mixed_far_inputs_factorise():
    """Inputs far outside contribute their one-hot limit; the others the 2-input basis.

    With equal widths, the limit of mu_jl / sum_l mu_jl for z_j -> +inf is 1 on the largest
    centre (-> -inf: the smallest). So for z = [1e3, a, -1e3, b] the 625-rule basis reshaped to
    (5, 5, 5, 5) in Fortran order is zero except on [4, :, 0, :], where it is the basis of (a, b).
    """
    basis = paper_basis()
    a, b = 0.37, -2.1
    w = basis.evaluate(np.array([1e3, a, -1e3, b])).reshape(5, 5, 5, 5, order="F")
    inner = FuzzyBasis((PAPER_CENTERS,) * 2, ((PAPER_WIDTH,) * 5,) * 2).evaluate_direct(np.array([a, b]))
    np.testing.assert_allclose(w[4, :, 0, :].ravel(order="F"), inner, rtol=1e-12, atol=1e-15)
    mask = np.ones_like(w, dtype=bool)
    mask[4, :, 0, :] = False
    assert np.all(w[mask] == 0.0)


@pytest.mark.parametrize("z", [1e3, 1e8, 1e16, 1e17, 1e200, -1e3, -1e8, -1e200, -1e300],
                         ids=lambda v: f"{v:g}")
def test_far_input_is_one_hot_limit(z):
    """For equal widths w(z) -> one-hot on the extreme centre as |z| -> inf (eq. 10 in exact
    arithmetic, and what the basis module's docstring promises: "Far outside the universe the
    basis is already the one-hot limit of the nearest set").

    Documents a bug: for |z| >~ 1e17 every distance |z - c_l| / s rounds to the same float, the
    shifted exponents all become 0 and the basis returns the *uniform* vector 1/m instead of the
    one-hot limit, a jump between z = 1e16 (one-hot) and z = 1e17 (uniform).
    """
    basis = FuzzyBasis((PAPER_CENTERS,), ((PAPER_WIDTH,) * 5,))
    w = basis.evaluate(np.array([z]))
    expected = np.zeros(5)
    expected[4 if z > 0 else 0] = 1.0
    np.testing.assert_array_equal(w, expected)


def test_far_input_unequal_widths_limit_is_widest_set():
    """With unequal widths the widest set dominates far away (its exponent decays slowest)."""
    basis = FuzzyBasis(((0.0, 1.0, 2.0),), ((1.0, 3.0, 0.5),))
    for z in (50.0, 1e3, -1e3, 1e8):
        w = basis.evaluate(np.array([z]))
        np.testing.assert_array_equal(w, [0.0, 1.0, 0.0])


# --------------------------------------------------------------------------------------------
# rule ordering
# --------------------------------------------------------------------------------------------

def test_rule_ordering_first_input_fastest_by_hand():
    """Rule k enumerates (l1, l2) in Fortran order, first input fastest: k = l1 + m1 * l2."""
    c1, s1 = (-1.0, 1.0), (1.0, 1.0)
    c2, s2 = (0.0, 1.0, 2.0), (0.5, 0.5, 0.5)
    basis = FuzzyBasis((c1, c2), (s1, s2))
    z1, z2 = 0.5, 1.8
    # per-input memberships written out
    m1 = [math.exp(-0.5 * ((z1 - c) / s) ** 2) for c, s in zip(c1, s1)]
    m2 = [math.exp(-0.5 * ((z2 - c) / s) ** 2) for c, s in zip(c2, s2)]
    n1 = [v / sum(m1) for v in m1]
    n2 = [v / sum(m2) for v in m2]
    expected = [
        n1[0] * n2[0],  # k = 0: (set 0 of z1, set 0 of z2)
        n1[1] * n2[0],  # k = 1: (1, 0)
        n1[0] * n2[1],  # k = 2: (0, 1)
        n1[1] * n2[1],  # k = 3: (1, 1)
        n1[0] * n2[2],  # k = 4: (0, 2)
        n1[1] * n2[2],  # k = 5: (1, 2)
    ]
    w = basis.evaluate(np.array([z1, z2]))
    np.testing.assert_allclose(w, expected, rtol=1e-12, atol=0)
    # z1 = 0.5 is nearer c1 = 1 and z2 = 1.8 nearest c2 = 2: rule (1, 2) = k 5 fires most
    assert int(np.argmax(w)) == 5
    # and the ordering is not the transposed one (last input fastest)
    transposed = np.array(expected).reshape(3, 2).T.ravel()
    assert not np.allclose(w, transposed, rtol=1e-3)


def test_wrong_number_of_inputs_raises():
    with pytest.raises(ValueError, match="expected 4 inputs"):
        paper_basis().evaluate(np.zeros(3))


def test_invalid_widths_raise():
    with pytest.raises(ValueError, match="widths"):
        FuzzyBasis(((0.0, 1.0),), ((1.0, 0.0),))
    with pytest.raises(ValueError, match="widths"):
        FuzzyBasis(((0.0, 1.0),), ((1.0, math.inf),))


# --------------------------------------------------------------------------------------------
# The factorised sums of the compiled loop: w^T theta and w_a^T w_b without forming w
# --------------------------------------------------------------------------------------------

@pytest.mark.parametrize("name", list(LAYOUTS))
def test_factorised_output_and_overlap_match_direct_sums(name):
    """``fuzzy_output`` (a chain of contractions) and ``basis_overlap`` (a product of per-input
    dot products) equal ``w^T theta`` and ``w_a^T w_b`` summed over the rules of eq. (10)."""
    centers, widths = LAYOUTS[name]
    basis = FuzzyBasis(centers, widths)
    rng = np.random.default_rng(zlib.crc32(name.encode()) + 1)
    lo = np.array([min(c) - 1.0 for c in centers])
    hi = np.array([max(c) + 1.0 for c in centers])
    for _ in range(30):
        z_a, z_b = rng.uniform(lo, hi), rng.uniform(lo, hi)
        theta = rng.normal(0.0, 2.0, basis.n_rules)
        w_a, w_b = basis.evaluate_direct(z_a), basis.evaluate_direct(z_b)
        direct_output = math.fsum(w_a * theta)
        scale = math.fsum(np.abs(w_a * theta))
        assert abs(basis.output(z_a, theta) - direct_output) <= 1e-13 * scale
        direct_overlap = math.fsum(w_a * w_b)
        assert basis.overlap(z_a, z_b) == pytest.approx(direct_overlap, rel=1e-12, abs=1e-300)


# --------------------------------------------------------------------------------------------
# The vectorisable exponential of the memberships
# --------------------------------------------------------------------------------------------

def _ulp_distance(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """Distance in units in the last place between non-negative doubles (their bit patterns are
    ordered like the values, subnormals included)."""
    return np.abs(a.view(np.int64) - b.view(np.int64))


def test_exp_nonpositive_within_one_ulp_of_math_exp():
    """Over the whole range the memberships use, ``[-746, 0]`` (the shifted exponents are <= 0;
    below -745.2 the result underflows to 0): dense random points, the ends, the subnormal range
    and the points where ``k = round(x / ln 2)`` changes. Measured maximum: 1 ulp (see
    docs/performance.md)."""
    import numba

    from fuzzyftc.fuzzy.exponential import exp_nonpositive

    @numba.njit
    def exp_all(x, out):
        for r in range(x.shape[0]):
            out[r] = exp_nonpositive(x[r])

    rng = np.random.default_rng(11)
    ln2 = math.log(2.0)
    halves = (np.arange(-1077, 1) + 0.5) * ln2  # where round(x / ln 2) switches
    points = np.concatenate([
        rng.uniform(-746.0, 0.0, 2_000_000),
        -rng.exponential(1e-3, 200_000),  # near 0, where exp(x) is near 1
        rng.uniform(-745.2, -708.0, 200_000),  # subnormal results
        np.nextafter(halves, 0.0), np.nextafter(halves, -np.inf), halves,
        [0.0, -0.0, -5e-324, -1e-300, -708.39641853226, -745.1332191019411, -745.1332191019412, -746.0],
    ])
    points = points[points >= -746.0]
    out = np.empty_like(points)
    exp_all(points, out)
    expected = np.array([math.exp(x) for x in points])
    errors = _ulp_distance(out, expected)
    assert errors.max() <= 1, f"max error {errors.max()} ulp at x = {points[errors.argmax()]!r}"
    assert out[points == 0.0].tolist() == [1.0, 1.0]  # the dominant set keeps its exact weight
    # below the range: 0; NaN propagates
    special = np.array([-746.5, -1e10, -np.inf, np.nan])
    exp_all(special, out[:4])
    assert out[:3].tolist() == [0.0, 0.0, 0.0] and math.isnan(out[3])

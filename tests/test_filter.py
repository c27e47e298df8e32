"""Butterworth low-pass H_L(s) (Fig. 1, Table 2, eq. 40) against Table 2, scipy and closed forms."""

import numpy as np
import pytest
from scipy import signal

from fuzzyftc.filters.butterworth import ButterworthFilter

# Table 2 of the paper, cutoff 1 rad/s, denominators highest power first (rounded to 3 decimals).
# The paper prints a_2 = 3.141 for order 4; the Butterworth polynomial has
# 2 + sqrt(2) = 3.41421..., so the printed value is a typo (3.141 for 3.414). We test the true
# coefficient here and document the typo in test_table2_order4_printed_a2_is_a_typo.
TABLE_2 = {
    2: [1.0, 1.414, 1.000],
    3: [1.0, 2.000, 2.000, 1.000],
    4: [1.0, 2.613, 3.414, 2.613, 1.000],
    5: [1.0, 3.236, 5.236, 5.236, 3.236, 1.000],
}
TABLE_2_PRINTED_ORDER4_A2 = 3.141


@pytest.mark.parametrize("order", sorted(TABLE_2))
def test_denominator_matches_table2(order):
    _, den = ButterworthFilter(order, 1.0).transfer_function()
    assert den.shape == (order + 1,)
    np.testing.assert_allclose(den, TABLE_2[order], rtol=0, atol=1e-3)
    # denominator() is the same polynomial, lowest power first, without the leading 1
    np.testing.assert_array_equal(ButterworthFilter(order, 1.0).denominator(), den[::-1][:-1])


def test_table2_order4_printed_a2_is_a_typo():
    """Table 2 prints a_2 = 3.141 for order 4; the Butterworth coefficient is 2 + sqrt(2)."""
    _, den = ButterworthFilter(4, 1.0).transfer_function()
    a2 = den[2]
    assert abs(a2 - (2 + np.sqrt(2))) <= 1e-12
    assert f"{a2:.3f}" == "3.414"
    assert abs(a2 - TABLE_2_PRINTED_ORDER4_A2) > 0.27  # the printed value is not the coefficient
    # the closed form for order 4: s^4 + a s^3 + (2 + sqrt 2) s^2 + a s + 1, a = sqrt(4 + 2 sqrt 2)
    np.testing.assert_allclose(den, [1, np.sqrt(4 + 2 * np.sqrt(2)), 2 + np.sqrt(2), np.sqrt(4 + 2 * np.sqrt(2)), 1],
                               rtol=1e-12)


def test_eq40_second_order_unit_cutoff():
    """Eq. (40): H_L(s) = 1 / (s^2 + 1.414 s + 1)."""
    num, den = ButterworthFilter(2, 1.0).transfer_function()
    np.testing.assert_allclose(num, [1.0], atol=1e-12)
    np.testing.assert_allclose(den, [1.0, np.sqrt(2.0), 1.0], rtol=1e-12)


def butterworth_closed_form(n: int, wc: float) -> np.ndarray:
    """Denominator from the poles wc exp(j pi (2k + n - 1) / (2n)), k = 1..n."""
    k = np.arange(1, n + 1)
    poles = wc * np.exp(1j * np.pi * (2 * k + n - 1) / (2 * n))
    return np.real(np.poly(poles))


@pytest.mark.parametrize("order", [1, 2, 3, 4, 5])
@pytest.mark.parametrize("cutoff", [0.5, 1.0, 7.3])
def test_against_scipy_and_closed_form(order, cutoff):
    num, den = ButterworthFilter(order, cutoff).transfer_function()
    b, a = signal.butter(order, cutoff, btype="low", analog=True)
    np.testing.assert_allclose(den, a, rtol=1e-12, atol=1e-12 * cutoff**order)
    np.testing.assert_allclose(num, np.atleast_1d(b), rtol=1e-12)
    expected = butterworth_closed_form(order, cutoff)
    np.testing.assert_allclose(den, expected, rtol=1e-12, atol=1e-12 * cutoff**order)
    # numerator a_0 = wc^n, so that the DC gain is 1
    assert abs(num[-1] - cutoff**order) <= 1e-12 * cutoff**order


@pytest.mark.parametrize("order", [1, 2, 3, 4, 5])
@pytest.mark.parametrize("cutoff", [0.5, 1.0, 7.3])
def test_gain_from_frequency_response(order, cutoff):
    filt = ButterworthFilter(order, cutoff)
    h = filt.frequency_response([0.0, cutoff])
    assert abs(h[0] - 1.0) <= 1e-12
    assert abs(abs(h[1]) - 1 / np.sqrt(2.0)) <= 1e-12
    # maximally flat magnitude |H|^2 = 1 / (1 + (w / wc)^(2n)) at other frequencies too
    w = cutoff * np.array([0.1, 0.5, 2.0, 10.0])
    np.testing.assert_allclose(np.abs(filt.frequency_response(w)) ** 2, 1 / (1 + (w / cutoff) ** (2 * order)),
                               rtol=1e-11)


def state_space_response(filt, omega):
    A, B, C, D = filt.state_space()
    n = A.shape[0]
    return np.array([(C @ np.linalg.solve(1j * w * np.eye(n) - A, B) + D)[0, 0] for w in omega])


@pytest.mark.parametrize("order", [1, 2, 3, 4, 5])
@pytest.mark.parametrize("cutoff", [0.5, 1.0, 7.3])
def test_gain_from_state_space(order, cutoff):
    filt = ButterworthFilter(order, cutoff)
    A, B, C, D = filt.state_space()
    assert A.shape == (order, order) and B.shape == (order, 1) and C.shape == (1, order)
    h0, hc = state_space_response(filt, [0.0, cutoff])
    assert abs(h0 - 1.0) <= 1e-12
    assert abs(abs(hc) - 1 / np.sqrt(2.0)) <= 1e-12
    # the whole response agrees with the transfer function
    omega = cutoff * np.array([0.0, 0.3, 1.0, 1.7, 4.0])
    np.testing.assert_allclose(state_space_response(filt, omega), filt.frequency_response(omega),
                               rtol=1e-11, atol=1e-13)
    # the state-space poles are the Butterworth poles: on the circle of radius wc, left half-plane
    poles = np.linalg.eigvals(A)
    np.testing.assert_allclose(np.abs(poles), cutoff, rtol=1e-9)
    assert np.all(poles.real < 0)


def test_state_space_companion_layout():
    """z = [u_f, u_f', ...]: ones on the superdiagonal, last row -a, B = a_0 e_n, C = e_1."""
    filt = ButterworthFilter(3, 2.0)
    A, B, C, D = filt.state_space()
    a = filt.denominator()  # [a0, a1, a2] = [8, 8, 4] for order 3 at wc = 2
    np.testing.assert_allclose(a, [8.0, 8.0, 4.0], rtol=1e-12)
    np.testing.assert_allclose(A, [[0, 1, 0], [0, 0, 1], [-8, -8, -4]], rtol=1e-12, atol=1e-12)
    np.testing.assert_allclose(B.ravel(), [0, 0, 8], rtol=1e-12)
    np.testing.assert_array_equal(C.ravel(), [1, 0, 0])
    np.testing.assert_array_equal(D, [[0.0]])


@pytest.mark.parametrize("order", [0, 6, -1, 10])
def test_bad_orders_raise(order):
    with pytest.raises(ValueError, match="order"):
        ButterworthFilter(order, 1.0)


@pytest.mark.parametrize("cutoff", [0.0, -1.0, np.inf, np.nan])
def test_bad_cutoffs_raise(cutoff):
    with pytest.raises(ValueError, match="cutoff"):
        ButterworthFilter(2, cutoff)

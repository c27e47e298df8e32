"""Companion matrix (26) and Lyapunov matrix (27) of the DAFFTTC error dynamics."""

import numpy as np
import pytest

from fuzzyftc.controllers.error_dynamics import companion_matrix, lyapunov_matrix

# Hurwitz K = [k_n, ..., k_1] of orders 1-4 (char poly s^n + k_1 s^(n-1) + ... + k_n)
HURWITZ_K = [
    [1.0],
    [3.7],
    [1.0, 2.0],                  # the presets: s^2 + 2 s + 1 = (s + 1)^2
    [25.0, 10.0],                # (s + 5)^2
    [0.5, 0.3],                  # lightly damped
    [6.0, 11.0, 6.0],            # (s + 1)(s + 2)(s + 3)
    [1.0, 3.0, 3.0],             # (s + 1)^3
    [24.0, 50.0, 35.0, 10.0],    # (s + 1)(s + 2)(s + 3)(s + 4)
    [1.0, 2.6131259, 3.4142136, 2.6131259],  # Butterworth order 4
]


def random_spd(n, seed):
    rng = np.random.default_rng(seed)
    M = rng.standard_normal((n, n))
    return M @ M.T + n * np.eye(n)


def check_lyapunov(K, Q, P):
    A = companion_matrix(K)
    Qm = np.asarray(Q, float) * np.eye(A.shape[0]) if np.ndim(Q) == 0 else np.asarray(Q, float)
    residual = A.T @ P + P @ A + Qm
    assert np.linalg.norm(residual) < 1e-10 * np.linalg.norm(Qm)
    np.testing.assert_array_equal(P, P.T)
    assert np.all(np.linalg.eigvalsh(P) > 0)


@pytest.mark.parametrize("K", HURWITZ_K, ids=lambda K: "K=" + ",".join(f"{v:g}" for v in K))
def test_residual_scalar_Q(K):
    for q in (1.0, 0.01, 250.0):
        P = lyapunov_matrix(K, q)
        assert P.shape == (len(K), len(K))
        check_lyapunov(K, q, P)


@pytest.mark.parametrize("K", HURWITZ_K, ids=lambda K: "K=" + ",".join(f"{v:g}" for v in K))
def test_residual_random_spd_Q(K):
    for seed in range(3):
        Q = random_spd(len(K), seed)
        P = lyapunov_matrix(K, Q)
        check_lyapunov(K, Q, P)


@pytest.mark.parametrize("k, q", [(1.0, 1.0), (2.0, 1.0), (0.1, 3.0), (40.0, 0.5)])
def test_first_order_closed_form(k, q):
    """n = 1: A = -k, so -2 k P = -q and P = q / (2 k)."""
    np.testing.assert_array_equal(companion_matrix([k]), [[-k]])
    P = lyapunov_matrix([k], q)
    assert P.shape == (1, 1)
    assert abs(P[0, 0] - q / (2 * k)) <= 1e-14 * q / (2 * k)


@pytest.mark.parametrize("k2, k1", [(1.0, 2.0), (25.0, 10.0), (0.5, 0.3), (3.0, 1.0)])
def test_second_order_closed_form(k2, k1):
    """n = 2, Q = I, A = [[0, 1], [-k2, -k1]]: from the three scalar equations of (27),
    p12 = 1 / (2 k2), p22 = (k2 + 1) / (2 k1 k2), p11 = k1 / (2 k2) + (k2 + 1) / (2 k1)."""
    P = lyapunov_matrix([k2, k1], 1.0)
    p12 = 1 / (2 * k2)
    p22 = (k2 + 1) / (2 * k1 * k2)
    p11 = k1 / (2 * k2) + (k2 + 1) / (2 * k1)
    np.testing.assert_allclose(P, [[p11, p12], [p12, p22]], rtol=1e-12)


def test_preset_P_B():
    """The presets (K = [1, 2], Q = I) give P = [[1.5, 0.5], [0.5, 0.5]], so P B = [0.5, 0.5]."""
    P = lyapunov_matrix([1.0, 2.0], 1.0)
    np.testing.assert_allclose(P, [[1.5, 0.5], [0.5, 0.5]], rtol=1e-13)


@pytest.mark.parametrize("K", HURWITZ_K + [[-1.0, 2.0], [1.0, 0.0, 0.5]],
                         ids=lambda K: "K=" + ",".join(f"{v:g}" for v in K))
def test_companion_matrix_char_poly(K):
    """det(sI - A) = s^n + k_1 s^(n-1) + ... + k_n with K = [k_n, ..., k_1]."""
    A = companion_matrix(K)
    n = len(K)
    assert A.shape == (n, n)
    expected = np.concatenate([[1.0], np.asarray(K, float)[::-1]])
    np.testing.assert_allclose(np.poly(A), expected, rtol=1e-9, atol=1e-9)
    # structure of (26): ones on the superdiagonal, last row -K, zeros elsewhere
    np.testing.assert_array_equal(A[-1], -np.asarray(K, float))
    if n > 1:
        np.testing.assert_array_equal(A[:-1], np.eye(n, k=1)[:-1])


@pytest.mark.parametrize("K, pole", [
    ([-1.0, 2.0], "0.4142"),           # s^2 + 2 s - 1: a pole at sqrt(2) - 1
    ([1.0, -2.0], "1.0"),              # (s - 1)^2
    ([0.0, 1.0], "0.0"),               # pole at 0
    ([1.0, 0.0], "1j"),                # s^2 + 1: on the imaginary axis
    ([-2.0], "2.0"),                   # s - 2
    ([1.0, 1.0, 0.0], "0.3412"),        # s^3 + s + 1: right-half-plane pair
    ([6.0, 11.0, 6.0, 0.0], "0.7912"),
])
def test_non_hurwitz_K_raises_naming_poles(K, pole):
    with pytest.raises(ValueError) as info:
        lyapunov_matrix(K, 1.0)
    message = str(info.value)
    assert "Hurwitz" in message and "poles" in message
    assert pole in message


@pytest.mark.parametrize("Q", [[[1.0, 0.5], [0.0, 1.0]], [[2.0, -1.0], [1.0, 2.0]]])
def test_non_symmetric_Q_raises(Q):
    with pytest.raises(ValueError, match="not symmetric"):
        lyapunov_matrix([1.0, 2.0], Q)


@pytest.mark.parametrize("Q, eig", [
    ([[1.0, 0.0], [0.0, -1.0]], "-1.0"),
    ([[1.0, 2.0], [2.0, 1.0]], "-1.0"),
    ([[0.0, 0.0], [0.0, 1.0]], "0.0"),   # semidefinite
    (-1.0, "-1.0"),
    (0.0, "0.0"),
])
def test_indefinite_Q_raises_naming_eigenvalues(Q, eig):
    with pytest.raises(ValueError) as info:
        lyapunov_matrix([1.0, 2.0], Q)
    message = str(info.value)
    assert "positive definite" in message and "eigenvalues" in message
    assert eig in message


def test_Q_of_wrong_shape_raises():
    with pytest.raises(ValueError, match="2x2"):
        lyapunov_matrix([1.0, 2.0], np.eye(3))

"""An independent implementation of the paper's closed loop, for tests: eq. (38), the fuzzy basis
by eq. (10) literally, DAFFTTC (14)-(18) with its robust options, the Butterworth filter from
scipy, every state (theta included) in one vector integrated by whoever calls ``rhs``.

It shares nothing with the kernel but :class:`fuzzyftc.fuzzy.basis.FuzzyBasis.evaluate_direct`
(itself checked against the closed form in test_fuzzy_basis.py).
"""

import math

import numpy as np
from scipy import signal
from scipy.linalg import solve_continuous_lyapunov

from fuzzyftc.fuzzy.basis import FuzzyBasis

# Table 4, eq. (38) written out again (spring_form = "paper": k r^2 / j_i in the own-angle term)
M = (2.0, 2.5)
J = (0.5, 0.625)
K_SPRING, R, B, L, G = 100.0, 0.5, 0.4, 0.5, 9.81

K_ERR = [1.0, 2.0]
Q_ERR = 1.0
PHI = 0.5
FILTERED_CENTERS = (-6.0, 0.0, 6.0)
FILTERED_WIDTH = 2.5
CENTERS = (-3.5, -1.5, 0.0, 1.5, 3.5)


def pendulums(x, ua):
    dx = np.empty(4)
    for i, other in ((0, 1), (1, 0)):
        dx[2 * i] = x[2 * i + 1]
        dx[2 * i + 1] = ((M[i] * G * R / J[i] - K_SPRING * R**2 / J[i]) * math.sin(x[2 * i])
                         + K_SPRING * R * (L - B) / (2 * J[i])
                         + K_SPRING * R**2 / (4 * J[i]) * math.sin(x[2 * other])
                         + ua[i] / J[i])
    return dx


def switching(s, kind, width):
    if kind == "sign":
        return float(np.sign(s))
    if kind == "sat":
        return min(1.0, max(-1.0, s / width))
    return math.tanh(s / width)


class IndependentLoop:
    """Z = [x (4), filter 1 (2), filter 2 (2), theta1 (N), theta2 (N), eps_hat (2), sigma (2)].

    ``gains``: gamma, eta, delta0, sigma0, eps_hat0, theta0; ``robust``: the robust term's
    switching function and width; ``leakage`` ("none", "sigma", "e") with ``leakage_gain`` and a
    ``dead_zone``, as in fuzzyftc.fuzzy.adaptive and controllers.daffttc (written here from the
    equations in their docstrings).
    """

    def __init__(self, faults: bool, filtered: bool = False, gains=None, K=K_ERR, Q=Q_ERR, robust=("tanh", PHI),
                 leakage="none", leakage_gain=0.0, dead_zone=0.0, limit=math.inf):
        A = np.array([[0.0, 1.0], [-K[0], -K[1]]])
        P = solve_continuous_lyapunov(A.T, -Q * np.eye(2))
        self.pb = P @ np.array([0.0, 1.0])
        num, den = signal.butter(2, 1.0, btype="low", analog=True)
        self.Af, self.Bf, self.Cf, self.Df = signal.tf2ss(num, den)
        self.faults = faults
        self.gains = {"gamma": 2.0, "eta": 1.5, "delta0": 1.5, "sigma0": 1.5, "eps_hat0": 0.0, "theta0": 0.0,
                      **(gains or {})}
        self.robust = robust
        self.leakage, self.leakage_gain, self.dead_zone, self.limit = leakage, leakage_gain, dead_zone, limit
        # A4 "state+filtered": each subsystem's basis gets its own filtered control as a 5th input
        self.filtered = filtered
        if filtered:
            self.basis = FuzzyBasis((CENTERS,) * 4 + (FILTERED_CENTERS,), ((1.6,) * 5,) * 4 + ((FILTERED_WIDTH,) * 3,))
        else:
            self.basis = FuzzyBasis((CENTERS,) * 4, ((1.6,) * 5,) * 4)
        self.n_rules = self.basis.n_rules

    def slices(self, Z):
        n = self.n_rules
        return (Z[:4], Z[4:6], Z[6:8], Z[8:8 + n], Z[8 + n:8 + 2 * n],
                Z[8 + 2 * n:10 + 2 * n], Z[10 + 2 * n:12 + 2 * n])

    def control(self, t, Z):
        x, f1, f2, th1, th2, eps, sig = self.slices(Z)
        s = np.empty(2)
        u = np.empty(2)
        ws = []
        for i, (th, f) in enumerate(((th1, f1), (th2, f2))):
            z = np.concatenate([x, self.Cf @ f]) if self.filtered else x
            w = self.basis.evaluate_direct(z)
            ws.append(w)
            e = np.array([math.sin(t) - x[2 * i], math.cos(t) - x[2 * i + 1]])
            s[i] = e @ self.pb
            u[i] = w @ th + switching(s[i], *self.robust) * eps[i] - sig[i] ** 2
        return ws, s, u

    def applied(self, t, x, u):
        u = np.clip(u, -self.limit, self.limit)
        if not self.faults:
            return u
        # Table 6 from t = 0 on both actuators (A9): rho u + (3 + 0.7 t + accuracy)
        rho = (3 + math.tanh(-t + 50 * x[2]) / 10) / 4
        ubar = 3.0 + 0.7 * t + (4 + x[0]) * math.cos(2 * t) - (2 + x[1]) * math.sin(2 * t)
        return rho * u + ubar

    def rhs(self, t, Z):
        x, f1, f2, th1, th2, eps, sig = self.slices(Z)
        w, s, u = self.control(t, Z)
        ua = self.applied(t, x, u)
        g = self.gains
        us = np.clip(u, -self.limit, self.limit)
        theta_rates, eps_rates = [], []
        for i, th in enumerate((th1, th2)):
            inside = abs(s[i]) < self.dead_zone
            leak = 0.0
            eps_rate = g["eta"] * abs(s[i])
            if self.leakage == "sigma":
                leak = self.leakage_gain
                eps_rate -= self.leakage_gain * eps[i]
            elif self.leakage == "e":
                leak = g["gamma"] * self.leakage_gain * abs(s[i])
                eps_rate -= g["eta"] * self.leakage_gain * abs(s[i]) * eps[i]
            theta_rates.append(np.zeros_like(th) if inside else g["gamma"] * s[i] * w[i] - leak * th)
            eps_rates.append(0.0 if inside else eps_rate)
        return np.concatenate([
            pendulums(x, ua),
            self.Af @ f1 + self.Bf[:, 0] * us[0],
            self.Af @ f2 + self.Bf[:, 0] * us[1],
            theta_rates[0], theta_rates[1],
            eps_rates,
            -g["delta0"] * sig,
        ])

    def initial(self):
        g = self.gains
        return np.concatenate([[math.pi / 6, 0.0, math.pi / 6, 0.0], np.zeros(4),
                               np.full(2 * self.n_rules, g["theta0"]),
                               np.full(2, g["eps_hat0"]), np.full(2, g["sigma0"])])

    def rk4(self, dt, steps, project=None):
        """Plain fixed-step RK4 of ``rhs`` (every stage state formed, theta included), with
        ``project(Z)`` applied after every step; returns the states at the samples."""
        Z = self.initial()
        out = [Z]
        for k in range(steps):
            t = k * dt
            k1 = self.rhs(t, Z)
            k2 = self.rhs(t + dt / 2, Z + dt / 2 * k1)
            k3 = self.rhs(t + dt / 2, Z + dt / 2 * k2)
            k4 = self.rhs(t + dt, Z + dt * k3)
            Z = Z + dt / 6 * (k1 + 2 * k2 + 2 * k3 + k4)
            if project is not None:
                Z = project(Z)
            out.append(Z)
        return np.array(out)

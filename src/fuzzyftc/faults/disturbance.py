"""Process disturbance ``d_i(t)`` and measurement noise (ambiguity A6), drawn before the run.

The paper applies "white Gaussian noise with variance 1.2". Our default reads it as a process
disturbance in each subsystem's highest-derivative channel (eq. 38's ``d_i``): Gaussian with the
given mean and variance, drawn once per sample period ``dt`` and held over it (a band-limited
white noise, as a fixed-step simulation of WGN does). Optionally clipped to ``[-clip, clip]``
around the mean, which makes it bounded as Assumption 1 asks. Measurement noise on every state is
the alternative reading, with its own mean and variance.

All draws are made here from one seeded generator, in a fixed order, so that the compiled loop
receives arrays and does only arithmetic: same scenario and seed give identical results.
"""

from __future__ import annotations

import math

import numpy as np


def gaussian_samples(rng: np.random.Generator, n_samples: int, mean, variance, clip: float) -> np.ndarray:
    """``(n_samples, len(mean))`` draws of ``mean + sqrt(variance) N(0, 1)``, clipped to ``mean +- clip``.

    A zero variance gives exactly ``mean`` as one row ``(1, len(mean))``, which the loop holds for
    every sample (and draws nothing, so other streams do not shift).
    """
    mean = np.asarray(mean, dtype=float)
    variance = np.asarray(variance, dtype=float)
    if not np.any(variance > 0):
        return mean.reshape(1, -1).copy()
    draws = mean + np.sqrt(variance) * rng.standard_normal((n_samples, mean.size))
    if math.isfinite(clip):
        draws = np.clip(draws, mean - clip, mean + clip)
    return draws

"""Studies made of many runs: the K, Q choice (ambiguity A2).

The paper never gives ``K`` (error dynamics, eq. 26) or ``Q`` (Lyapunov equation, eq. 27). We
choose them with the tool itself: ``K`` places a double pole of the error dynamics at ``-p``,
``K = [p^2, 2p]`` (critically damped, ``det(sI - A) = (s + p)^2``), and ``Q = q I``. Over a grid
of ``p`` and ``q`` we run the three paper cases and score each pair by the mean tracking RMSE
over both outputs and the three cases; a pair for which any run diverges scores ``inf``. The
chosen pair is the best one that keeps a margin: the pair with the same ``p`` and the next larger
``q`` of the grid must stay bounded too, so that the default does not sit on the edge of
divergence. ``gamma``, ``eta`` and ``delta0`` stay at Table 3's values.

Note the scale: ``P`` is linear in ``Q``, so ``s = e^T P B`` and with it the adaptation rates of
(16)-(17) grow with ``q``; ``q`` acts as an adaptation gain on top of ``gamma`` and ``eta``.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass, field

import numpy as np

from .scenarios import load_scenario
from .simulation import simulate_batch

PAPER_CASES = ("paper-case1", "paper-case2", "paper-case3")
DEFAULT_POLES = (0.5, 0.75, 1.0, 1.5, 2.0, 3.0, 5.0, 8.0)
DEFAULT_Q_SCALES = (1.0, 3.0, 10.0, 30.0, 100.0, 300.0)


def error_dynamics_gain(pole: float) -> list[float]:
    """``K = [p^2, 2p]``: a double pole of the second-order error dynamics at ``-p``."""
    return [pole * pole, 2.0 * pole]


def tracking_objective(results) -> float:
    """Mean tracking RMSE over every output of every result; ``inf`` if any run diverged."""
    if any(r.diverged for r in results):
        return math.inf
    return float(np.mean([v["rmse"] for r in results for v in r.metrics()["outputs"].values()]))


@dataclass
class GainSweep:
    """Outcome of :func:`gain_sweep`: the objective over the grid and the chosen pair."""

    poles: tuple[float, ...]
    q_scales: tuple[float, ...]
    cases: tuple[str, ...]
    objective: np.ndarray  # (len(poles), len(q_scales))
    per_case: dict = field(default_factory=dict)  # case -> (len(poles), len(q_scales)) mean RMSE
    diverged: np.ndarray | None = None

    @property
    def qualifies(self) -> np.ndarray:
        """Pairs with a finite objective whose next larger ``q`` (same ``p``) is finite too."""
        finite = np.isfinite(self.objective)
        margin = np.ones_like(finite)
        margin[:, :-1] = finite[:, 1:]
        return finite & margin

    @property
    def best(self) -> tuple[float, float]:
        """``(p, q)`` minimising the objective among the pairs that keep the margin."""
        score = np.where(self.qualifies, self.objective, np.inf)
        r, c = np.unravel_index(np.argmin(score), score.shape)
        return self.poles[r], self.q_scales[c]

    def to_dict(self) -> dict:
        best_p, best_q = self.best
        clean = lambda a: [[None if not math.isfinite(v) else v for v in row] for row in np.asarray(a).tolist()]
        return {
            "method": "K = [p^2, 2p] (double pole at -p), Q = q I; objective = mean tracking RMSE over "
            "both outputs and the cases; inf if any run diverges; chosen: the best pair whose "
            "next larger q on the grid also stays bounded",
            "poles": list(self.poles),
            "q_scales": list(self.q_scales),
            "cases": list(self.cases),
            "objective": clean(self.objective),
            "per_case": {k: clean(v) for k, v in self.per_case.items()},
            "best": {"pole": best_p, "q": best_q, "K": error_dynamics_gain(best_p), "Q": best_q},
        }


def gain_sweep(
    poles=DEFAULT_POLES,
    q_scales=DEFAULT_Q_SCALES,
    cases=PAPER_CASES,
    overrides=None,
    progress: Callable[[int], None] | None = None,
) -> GainSweep:
    """Run every case for every ``(p, q)`` and score the pairs (see the module docstring)."""
    grid = [(p, q) for p in poles for q in q_scales]
    scenarios = [
        load_scenario(case, {**(overrides or {}), "controller.K": error_dynamics_gain(p), "controller.Q": q})
        for p, q in grid
        for case in cases
    ]
    results = simulate_batch(scenarios, keep="metrics", progress=progress or False)
    shape = (len(poles), len(q_scales))
    objective = np.empty(shape)
    diverged = np.zeros(shape, dtype=bool)
    per_case = {case: np.empty(shape) for case in cases}
    for idx in range(len(grid)):
        r, c = divmod(idx, len(q_scales))
        chunk = results[idx * len(cases) : (idx + 1) * len(cases)]
        objective[r, c] = tracking_objective(chunk)
        diverged[r, c] = any(res.diverged for res in chunk)
        for case, res in zip(cases, chunk):
            per_case[case][r, c] = tracking_objective([res])
    return GainSweep(tuple(poles), tuple(q_scales), tuple(cases), objective, per_case, diverged)

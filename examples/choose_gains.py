"""The K, Q study of ambiguity A2, as recorded in docs/reproduction.md.

    python examples/choose_gains.py [OUT_DIR]      (default: docs/)

Runs the three paper cases over a grid of error-dynamics poles p (K = [p^2, 2p]) and Lyapunov
scales q (Q = q I), scores each pair by the mean tracking RMSE, and writes kq_sweep.json and
kq_sensitivity.png. See fuzzyftc.studies for the method and the margin rule of the choice.
"""

import json
import sys
from pathlib import Path

from rich.progress import Progress

from fuzzyftc.metrics import to_json_ready
from fuzzyftc.plotting import plot_sensitivity
from fuzzyftc.studies import DEFAULT_POLES, DEFAULT_Q_SCALES, PAPER_CASES, gain_sweep

out = Path(sys.argv[1] if len(sys.argv) > 1 else Path(__file__).parent.parent / "docs")
out.mkdir(parents=True, exist_ok=True)
with Progress() as progress:
    task = progress.add_task("K, Q sweep", total=len(DEFAULT_POLES) * len(DEFAULT_Q_SCALES) * len(PAPER_CASES))
    sweep = gain_sweep(progress=lambda n: progress.advance(task, n))
(out / "kq_sweep.json").write_text(json.dumps(to_json_ready(sweep.to_dict()), indent=2) + "\n")
plot_sensitivity(sweep.poles, sweep.q_scales, sweep.objective, out / "kq_sensitivity.png",
                 "pole p (K = [p², 2p])", "Q = q I", "mean tracking RMSE over the three paper cases [rad]")
print("p \\ q  " + "  ".join(f"{q:>8g}" for q in sweep.q_scales))
for p, row in zip(sweep.poles, sweep.objective):
    print(f"{p:<6g} " + "  ".join(f"{v:8.4f}" if v != float("inf") else "diverged" for v in row))
p, q = sweep.best
print(f"chosen: p = {p:g}, K = {[p * p, 2 * p]}, Q = {q:g} I")

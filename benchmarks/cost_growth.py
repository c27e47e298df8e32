"""How the cost of one run grows: with the horizon (steps), the rule count (fuzzy inputs and sets
per input) and the filter order. It should be linear in steps and in rules.

Each point is the best of several kernel runs (metrics only, one thread) of paper-case3 with one
setting changed; a least-squares line through each series gives the cost per step and per rule.

    python benchmarks/cost_growth.py [--quick]

Writes benchmarks/results/cost_growth.json and (not with --quick) docs/cost_growth.png, which
also draws benchmarks/results/cost_growth_before.json, the same series measured before issue 11.
"""

from __future__ import annotations

import sys
import time
from pathlib import Path

import numpy as np

import fuzzyftc
from fuzzyftc.simulation.engine import compile_scenario, run_compiled

from results_io import save

HERE = Path(__file__).parent



def kernel_seconds(overrides, repeats=7):
    compiled = compile_scenario(fuzzyftc.load_scenario("paper-case3", overrides))
    run_compiled(compiled, 0)
    times = []
    for _ in range(repeats):
        t0 = time.perf_counter()
        run_compiled(compiled, 0)
        times.append(time.perf_counter() - t0)
    return min(times)


def linear_fit(x, y):
    slope, intercept = np.polyfit(np.asarray(x, float), np.asarray(y, float), 1)
    predicted = slope * np.asarray(x, float) + intercept
    worst = float(np.max(np.abs(predicted - y) / np.asarray(y)))
    return float(slope), float(intercept), worst


def main(quick: bool = False) -> dict:
    repeats = 3 if quick else 7
    out = {}
    horizons = (2.0, 5.0, 10.0) if quick else (5.0, 10.0, 20.0, 40.0, 80.0)
    # faults from t = 0, so that every step costs the same (before the paper's T_f = 5 s no fault
    # expression is evaluated, and the first 5 s are cheaper)
    from_start = {f"faults.{i}.start": 0.0 for i in range(4)}
    rows = [(T, kernel_seconds({"sim.T": T, **from_start}, repeats)) for T in horizons]
    steps = [T / 0.01 for T, _ in rows]
    slope, intercept, worst = linear_fit(steps, [s for _, s in rows])
    out["horizon"] = {"T": list(horizons), "seconds": [s for _, s in rows], "seconds_per_step": slope,
                      "intercept_s": intercept, "worst_relative_deviation": worst}
    print("horizon: T [s]   steps   time [ms]   per step [us]")
    for (T, s), n in zip(rows, steps):
        print(f"        {T:7g} {n:7.0f} {s * 1e3:11.2f} {s / n * 1e6:13.3f}")
    print(f"  linear fit: {slope * 1e6:.3f} us per step, worst deviation {worst:.1%}\n")

    # rule count: 4 state inputs with m sets each (m^4 rules), and 1-4 inputs with 5 sets
    T = 5.0 if quick else 20.0
    set_counts = (2, 3, 4) if quick else (2, 3, 4, 5, 6, 7)
    rule_rows = []
    for m in set_counts:
        centers = list(np.linspace(-3.5, 3.5, m))
        rule_rows.append((m**4, kernel_seconds({"sim.T": T, "fuzzy.centers": centers}, repeats)))
    input_sets = [["x11"], ["x11", "x21"], ["x11", "x12", "x21"], ["x11", "x12", "x21", "x22"]]
    input_rows = [(5 ** len(s), kernel_seconds({"sim.T": T, "fuzzy.states": s}, repeats)) for s in input_sets]
    slope_r, intercept_r, worst_r = linear_fit([r for r, _ in rule_rows], [s for _, s in rule_rows])
    n_steps = T / 0.01
    out["rules"] = {"sets_per_input": list(set_counts), "rules": [r for r, _ in rule_rows],
                    "seconds": [s for _, s in rule_rows], "seconds_per_rule_step": slope_r / n_steps,
                    "intercept_per_step_s": intercept_r / n_steps, "worst_relative_deviation": worst_r,
                    "by_inputs": {"inputs": [len(s) for s in input_sets], "rules": [r for r, _ in input_rows],
                                  "seconds": [s for _, s in input_rows]}}
    print(f"rules (4 inputs, m sets each), T = {T:g} s:  rules   time [ms]   per step [us]")
    for r, s in rule_rows:
        print(f"{'':44s}{r:5d} {s * 1e3:11.2f} {s / n_steps * 1e6:13.3f}")
    print(f"  linear fit: {slope_r / n_steps * 1e9:.3f} ns per rule and step, {intercept_r / n_steps * 1e6:.2f} us per step "
          f"without rules, worst deviation {worst_r:.1%}")
    print("rules (1-4 inputs, 5 sets each):", ", ".join(f"{r} rules {s * 1e3:.2f} ms" for r, s in input_rows), "\n")

    orders = (1, 3, 5) if quick else (1, 2, 3, 4, 5)
    order_rows = [(o, kernel_seconds({"sim.T": T, "filter.order": o, "fuzzy.inputs": "state+filtered",
                                      "fuzzy.filtered_centers": [-6.0, 0.0, 6.0]}, repeats)) for o in orders]
    out["filter_order"] = {"orders": list(orders), "seconds": [s for _, s in order_rows],
                           "note": "fuzzy.inputs = state+filtered (u_f is a fuzzy input, 3 sets: 1875 rules)"}
    print("filter order (u_f as a 5th fuzzy input with 3 sets):",
          ", ".join(f"order {o}: {s * 1e3:.2f} ms" for o, s in order_rows))
    save("cost_growth", out, quick)
    if not quick:
        plot(out, HERE.parent / "docs" / "cost_growth.png")
    return out


def plot(out: dict, path: Path) -> None:
    """Cost per run against the horizon and against the rule count, now and before issue 11."""
    import json

    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    series = {"after issue 11": out}
    before = HERE / "results" / "cost_growth_before.json"
    if before.is_file():
        series["before issue 11"] = json.loads(before.read_text())
    fig, (left, right) = plt.subplots(1, 2, figsize=(10, 4))
    for (label, data), style in zip(series.items(), ("o-", "s--")):
        h = data["horizon"]
        left.plot(h["T"], np.array(h["seconds"]) * 1e3, style, label=f"{label}: {h['seconds_per_step'] * 1e6:.2f} us/step")
        r = data["rules"]
        right.plot(r["rules"], np.array(r["seconds"]) * 1e3, style,
                   label=f"{label}: {r['seconds_per_rule_step'] * 1e9:.2f} ns/rule/step + "
                         f"{r['intercept_per_step_s'] * 1e6:.2f} us/step")
    left.set_xlabel("horizon T [s] (dt = 0.01)")
    left.set_ylabel("kernel time per run [ms]")
    left.set_title("paper-case3, faults from t = 0")
    right.set_xlabel("rules (4 inputs, m sets each)")
    right.set_ylabel("kernel time per run [ms], T = 20 s")
    right.set_title("rule count")
    for ax in (left, right):
        ax.grid(alpha=0.3)
        ax.legend(fontsize=8)
    fig.tight_layout()
    fig.savefig(path, dpi=110)


if __name__ == "__main__":
    main(quick="--quick" in sys.argv)

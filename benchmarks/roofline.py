"""The roofline of one paper-case3 run: flops and bytes per RK4 step of each part of the kernel,
the rate each part reaches (timed alone, on the paper's data), and where the whole kernel stands,
before and after issue 11. Draws docs/roofline.png.

Counts (per step: 4 RK4 stages, 2 subsystems, one shared basis of 4 inputs x 5 sets = 625 rules)
are read off the code; bytes are the loads and stores of float64 the code issues (L1 traffic, all
of it L1- or L2-resident). "After" rates are measured here: each part's compiled helper in a
loop on the data of a real run, best of several. "Before" rates are the profile of the kernel
before the issue (docs/performance.md, "What the profile shows": the kernel timed with one part
removed at a time), with the counts of that code; its scalar rest is the PID kernel of that code.

    python benchmarks/roofline.py [--quick]

Writes benchmarks/results/roofline.json and docs/roofline.png.
"""

from __future__ import annotations

import sys
import time
from pathlib import Path

import numba
import numpy as np
from results_io import save

HERE = Path(__file__).parent
GHZ = 2.6e9
ROOFS = {"512-bit FMA peak": 2 * 8 * 2 * GHZ, "256-bit FMA peak": 2 * 4 * 2 * GHZ, "scalar FMA peak": 2 * 2 * GHZ}
L1_BYTES_PER_S = 2 * 64 * GHZ  # two 512-bit loads per cycle
STEPS = 2000


def contraction_traffic(sizes=(625, 125, 25), m=5):
    """Loads and stores (in float64) of one w^T theta: per level, the values once, the output
    re-read and re-written by each pass after the first (passes of up to 4 terms)."""
    words = 0
    for size in sizes:
        block = size // m
        passes = 1 + -(-(m - 1) // 4)
        words += size + block * (2 * passes - 1)
    return words + 2 * 5  # the last input: 5 loads of each operand


AFTER = {  # part: (flops per step, bytes per step)
    "memberships (20 sets, polynomial exp)": (4 * 20 * (4 + 3 + 34 + 2) + 4 * 4, 4 * 20 * 8 * 8),
    "product t-norm (5 + 25 + 125)": (4 * 155, 4 * 155 * 16),
    "overlaps w_m^T w_(m-1) (per-input dots)": (3 * 44, 3 * 40 * 8),
    "w^T theta (contractions, 2 subsystems)": (4 * 2 * 780 * 2, 4 * 2 * contraction_traffic() * 8),
    "theta step (2 x 625 x 4 FMA)": (2 * 625 * 9, 2 * (625 * 2 + 5 * 4 * 125) * 8),
    "plant, faults, references, filter, RK4, metrics": (600, 2000),
}
BEFORE = {  # part: (flops per step, bytes per step, seconds per run), docs/performance.md before issue 11
    "memberships (20 sets, libm exp)": (4 * 180 + 80 * 20, 4 * 20 * 6 * 8, 1.8e-3),
    "firing strengths (5 + 25 + 125 + 625)": (4 * 780, 4 * 780 * 16, 1.1e-3),
    "w^T theta, w^T w', theta step (dots)": (4 * 2 * 1250 + 3 * 1250 + 10000, (4 * 2 + 3) * 625 * 16 + 2 * 625 * 6 * 8,
                                              1.6e-3),
    # the PID kernel of the code before the issue (1.69 ms, measured with it, docs/performance.md)
    "plant, faults, references, filter, RK4, metrics": (600, 2000, 1.69e-3),
}
KERNEL_BEFORE = (28194, 6.45e-3)  # flops per step, seconds per run (docs/performance.md)


def best_of(function, *args, repeats=7):
    function(*args)
    times = []
    for _ in range(repeats):
        t0 = time.perf_counter()
        function(*args)
        times.append(time.perf_counter() - t0)
    return min(times)


def measure_after(repeats: int) -> dict:
    """Seconds per run (2000 steps) of each part, each compiled helper looped on a real run's data."""
    import fuzzyftc
    from fuzzyftc.fuzzy.adaptive import approximator_advance
    from fuzzyftc.fuzzy.basis import basis_overlap, fuzzy_output, normalized_memberships, rule_products
    from fuzzyftc.simulation.engine import compile_scenario, run_compiled
    from fuzzyftc.numba_internals import unmanaged

    compiled = compile_scenario(fuzzyftc.load_scenario("paper-case3"))
    ap = compiled.controller_data.approximator
    z = np.array([0.3, -0.1, 0.2, 0.05])

    @numba.njit
    def memberships(ap, z, steps):
        ap = unmanaged(ap)
        for _ in range(steps):
            for stage in range(4):
                z[0] += 1e-7  # a changing input, so that nothing is hoisted
                normalized_memberships(z, 4, ap.centers, ap.inverse_widths, ap.n_sets, ap.lower, ap.upper, 0,
                                       ap.memberships[stage, 0])

    @numba.njit
    def products(ap, steps):
        ap = unmanaged(ap)
        for _ in range(steps):
            for stage in range(4):
                rule_products(ap.memberships[stage, 0], 3, ap.n_sets, 0, ap.products[stage, 0])

    @numba.njit
    def overlaps(ap, steps):
        ap = unmanaged(ap)
        total = 0.0
        for _ in range(steps):
            for stage in range(1, 4):
                total += basis_overlap(ap.memberships[stage, 0], ap.memberships[stage - 1, 0], 4, ap.n_sets, 0)
        return total

    @numba.njit
    def outputs(ap, steps):
        ap = unmanaged(ap)
        total = 0.0
        for _ in range(steps):
            for stage in range(4):
                for i in range(2):
                    total += fuzzy_output(ap.memberships[stage, 0], 4, ap.n_sets, i, ap.theta[i], ap.scratch)
        return total

    @numba.njit
    def steps_of_theta(ap, steps):
        ap = unmanaged(ap)
        weights = (0.01 / 6, 0.01 / 3, 0.01 / 3, 0.01 / 6)
        for _ in range(steps):
            approximator_advance(ap, weights)

    memberships(ap, z, 1)  # fill the stage memberships with real values first
    parts = {
        "memberships (20 sets, polynomial exp)": best_of(memberships, ap, z, STEPS, repeats=repeats),
        "product t-norm (5 + 25 + 125)": best_of(products, ap, STEPS, repeats=repeats),
        "overlaps w_m^T w_(m-1) (per-input dots)": best_of(overlaps, ap, STEPS, repeats=repeats),
        "w^T theta (contractions, 2 subsystems)": best_of(outputs, ap, STEPS, repeats=repeats),
        "theta step (2 x 625 x 4 FMA)": best_of(steps_of_theta, ap, STEPS, repeats=repeats),
    }
    pid = compile_scenario(fuzzyftc.load_scenario("paper-case3", {"controller.kind": "pid"}))
    # "after": the fault expressions compiled, as a batch runs them (fuzzyftc.faults.compiled)
    parts["plant, faults, references, filter, RK4, metrics"] = best_of(
        run_compiled, pid, 0, None, "compiled", repeats=repeats
    )
    kernel = compile_scenario(fuzzyftc.load_scenario("paper-case3"))
    run_compiled(kernel, 0, None, "compiled")
    whole = min(best_of(run_compiled, kernel, 0, None, "compiled", repeats=1) for _ in range(repeats))
    return {"parts_s": parts, "kernel_s": whole}


def plot(rows: dict, path: Path) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, ax = plt.subplots(figsize=(9, 6))
    x = np.logspace(-2.5, 1.5, 200)
    for name, peak in ROOFS.items():
        ax.plot(x, np.minimum(peak, L1_BYTES_PER_S * x) / 1e9, lw=1, ls="-" if "512" in name else "--",
                color="0.3" if "512" in name else "0.6")
        ax.text(x[-1], peak / 1e9 * 1.05, name, ha="right", va="bottom", fontsize=8, color="0.3")
    ax.text(0.02, L1_BYTES_PER_S * 0.02 / 1e9 * 1.3, "L1 loads (2 x 64 B per cycle)", rotation=33, fontsize=8,
            color="0.3")
    markers = {"before": "o", "after": "s"}
    for when in ("before", "after"):
        for i, (name, (flops, nbytes, seconds)) in enumerate(rows[when]["parts"].items()):
            intensity, rate = flops / nbytes, flops * STEPS / seconds / 1e9
            ax.scatter(intensity, rate, marker=markers[when], s=40, color=f"C{i}",
                       facecolors="none" if when == "before" else f"C{i}",
                       label=f"{when}: {name}")
        flops, nbytes, seconds = rows[when]["kernel"]
        ax.scatter(flops / nbytes, flops * STEPS / seconds / 1e9, marker="*", s=220,
                   color="k" if when == "after" else "0.6",
                   label=f"{when}: whole kernel ({seconds * 1e3:.2f} ms per run)")
    if rows.get("lanes_s"):  # the lanes path, per run, from benchmarks/lanes_throughput.py (1 thread)
        flops, nbytes, _ = rows["after"]["kernel"]
        ax.scatter(flops / nbytes, flops * STEPS / rows["lanes_s"] / 1e9, marker="X", s=120, color="C3",
                   label=f"after: lanes path, per run ({rows['lanes_s'] * 1e3:.1f} ms, 1 thread)")
    ax.set_xscale("log")
    ax.set_yscale("log")
    ax.set_xlabel("arithmetic intensity [flop / byte of float64 loads and stores]")
    ax.set_ylabel("rate [GFLOP/s], one core")
    ax.set_title("paper-case3, one run on one core: each part timed alone (before: open, after: filled)")
    ax.set_ylim(0.05, 300)
    ax.legend(fontsize=7, loc="lower right", ncol=1)
    ax.grid(True, which="both", alpha=0.2)
    fig.tight_layout()
    fig.savefig(path, dpi=110)


def main(quick: bool = False) -> dict:
    measured = measure_after(3 if quick else 9)
    after_bytes = sum(b for _, b in AFTER.values())
    after_flops = sum(f for f, _ in AFTER.values())
    rows = {
        "before": {"parts": {k: v for k, v in BEFORE.items()},
                   "kernel": (KERNEL_BEFORE[0], sum(b for _, b, _ in BEFORE.values()), KERNEL_BEFORE[1])},
        "after": {"parts": {k: (f, b, measured["parts_s"][k]) for k, (f, b) in AFTER.items()},
                  "kernel": (after_flops, after_bytes, measured["kernel_s"])},
    }
    lanes = HERE / "results" / "lanes_throughput.json"
    if lanes.is_file():
        import json

        single = [r for r in json.loads(lanes.read_text())["rows"] if r["lanes"] and r["workers"] == 1]
        rows["lanes_s"] = 1.0 / single[0]["runs_per_second"] if single else None
    print(f"{'part':52s} {'flop/step':>9s} {'B/step':>8s} {'flop/B':>7s} {'ms/run':>7s} {'GFLOP/s':>8s}")
    for when in ("before", "after"):
        print(when)
        entries = list(rows[when]["parts"].items()) + [("whole kernel", rows[when]["kernel"])]
        for name, (flops, nbytes, seconds) in entries:
            print(f"  {name:50s} {flops:9d} {nbytes:8d} {flops / nbytes:7.2f} {seconds * 1e3:7.3f} "
                  f"{flops * STEPS / seconds / 1e9:8.2f}")
    limit = after_flops * STEPS / ROOFS["512-bit FMA peak"]
    print(f"after: {after_flops} flops per step; at the 512-bit peak a run would take {limit * 1e3:.2f} ms, "
          f"the kernel takes {measured['kernel_s'] * 1e3:.2f} ms ({measured['kernel_s'] / limit:.1f}x)")
    if not quick:
        plot(rows, HERE.parent / "docs" / "roofline.png")
    save("roofline", {"rows": rows, "flops_per_step_after": after_flops, "limit_512_s": limit}, quick)
    return rows


if __name__ == "__main__":
    main(quick="--quick" in sys.argv)

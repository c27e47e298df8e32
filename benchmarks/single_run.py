"""One run of paper-case3 (20 s, dt = 0.01): fuzzyftc against a NumPy loop and python-control.

Prints a table and writes benchmarks/results/single_run.json:

- fuzzyftc ``simulate`` (the compiled kernel; best of N after a warm-up) and the kernel alone
  with metrics only;
- the NumPy loop of benchmarks/numpy_loop.py (same discretisation, stepping in Python), with the
  largest state difference against fuzzyftc;
- the same closed loop as a python-control ``nlsys`` through ``input_output_response``;
- the arithmetic limit: the step's operation count (docs/performance.md) over this machine's
  measured rates for fused multiply-adds, L1-resident dot products and ``exp``.

    python benchmarks/single_run.py            # full comparison (about half a minute)
    python benchmarks/single_run.py --quick    # shorter horizon for the baselines (CI smoke test)
"""

from __future__ import annotations

import math
import platform
import sys
import time
from pathlib import Path

import numba
import numpy as np

HERE = Path(__file__).parent
sys.path.insert(0, str(HERE))

import numpy_loop  # noqa: E402
import python_control_loop  # noqa: E402
from results_io import save  # noqa: E402

import fuzzyftc  # noqa: E402
from fuzzyftc.simulation.engine import compile_scenario, run_compiled  # noqa: E402

# Operation count of one RK4 step of the paper configuration (2 subsystems, one shared basis of
# 4 inputs x 5 sets = 625 rules), as implemented in fuzzyftc/simulation/kernel.py; see
# docs/performance.md for the line-by-line count.
RULES = 625
FLOPS_PER_STAGE = (
    12  # reference derivatives and error vectors (2 subsystems)
    + 8  # sliding variables s = e^T P B
    + 20 * 9  # 4 inputs x 5 sets: distance, shifted exponent, normalisation
    + (5 + 25 + 125 + 625)  # product t-norm as a chain of outer products
    + 2 * (2 * RULES + 13)  # per subsystem: w^T theta (625 FMA), stage increment, robust term, rates
    + 30 + 12 + 30  # faults (Table 6 expressions), filter, plant (38)
)
FLOPS_PER_STEP = 4 * FLOPS_PER_STAGE + 3 * (2 * RULES + 24) + 12 * 5 + 2 * RULES * 8  # + w.w_prev, RK4 updates
TRANSCENDENTALS_PER_STEP = 4 * (20 + 2 * 2 + 2 + 3)  # exp of the memberships, sin/cos of y_d, plant, faults


@numba.njit(cache=True, fastmath=True)
def _fma_peak(n_iter):
    # 8 independent accumulator vectors of 8 lanes: bounded by FMA throughput, not latency
    acc = np.zeros(64)
    a = np.full(64, 1.0000001)
    b = np.full(64, 0.9999999)
    for _ in range(n_iter):
        for j in range(64):
            acc[j] = acc[j] * a[j] + b[j]
    return acc.sum()


@numba.njit(cache=True, fastmath=True)
def _dot_rate(n_iter, w, theta):
    total = 0.0
    for _ in range(n_iter):
        s = 0.0
        for r in range(w.shape[0]):
            s += w[r] * theta[r]
        total += s
    return total


@numba.njit(cache=True)
def _exp_rate(n_iter):
    total = 0.0
    x = -0.1
    for i in range(n_iter):
        total += math.exp(x - 1e-9 * i)
    return total


def cpu_hz() -> float:
    """Clock frequency from /proc/cpuinfo (Linux), else nan."""
    try:
        for line in Path("/proc/cpuinfo").read_text().splitlines():
            if line.startswith("cpu MHz"):
                return float(line.split(":")[1]) * 1e6
    except OSError:
        pass
    return math.nan


def machine_rates() -> dict:
    """On one core: the theoretical FMA peak of the 256-bit vectors Numba emits here (2 FMA units x
    4 lanes x 2 flops per cycle), and measured: an array FMA loop, an L1-resident dot product of
    625 terms (the kernel's dominant operation), and the cost of one ``math.exp``."""
    _fma_peak(10), _dot_rate(10, np.ones(RULES), np.ones(RULES)), _exp_rate(10)
    n = 2_000_000
    t0 = time.perf_counter(); _fma_peak(n); fma = 2 * 64 * n / (time.perf_counter() - t0)
    w, th = np.random.rand(RULES), np.random.rand(RULES)
    n = 200_000
    t0 = time.perf_counter(); _dot_rate(n, w, th); dot = 2 * RULES * n / (time.perf_counter() - t0)
    n = 10_000_000
    t0 = time.perf_counter(); _exp_rate(n); exp_s = (time.perf_counter() - t0) / n
    return {"theoretical_fma_flops_per_s": 16 * cpu_hz(), "fma_flops_per_s": fma, "dot_flops_per_s": dot,
            "exp_seconds": exp_s}


def best_of(fn, repeats):
    times = []
    for _ in range(repeats):
        t0 = time.perf_counter()
        fn()
        times.append(time.perf_counter() - t0)
    return min(times), float(np.median(times))


def main(quick: bool = False) -> dict:
    scenario = fuzzyftc.load_scenario("paper-case3")
    fuzzyftc.simulate(scenario)  # compile or load the kernel
    compiled = compile_scenario(scenario)
    # interleaved, best of 20: the machine is shared, and a quiet moment should count for both
    sims, kernels = [], []
    for _ in range(20):
        sims.append(best_of(lambda: fuzzyftc.simulate(scenario), 1)[0])
        kernels.append(best_of(lambda: run_compiled(compiled, 0), 1)[0])
    t_sim, t_sim_median, t_kernel = min(sims), float(np.median(sims)), min(kernels)
    result = fuzzyftc.simulate(scenario)

    horizon = 2.0 if quick else scenario.sim.T
    numpy_times = []
    for _ in range(1 if quick else 3):  # best of three, as for fuzzyftc: the machine is shared
        t0 = time.perf_counter()
        _, x_np, _, _ = numpy_loop.simulate_preset("paper-case3", T=horizon)
        numpy_times.append(time.perf_counter() - t0)
    t_numpy = min(numpy_times) * scenario.sim.T / horizon
    diff = float(np.max(np.abs(x_np - result.x[: x_np.shape[0]])))

    pc_horizon = 1.0 if quick else scenario.sim.T
    t0 = time.perf_counter()
    python_control_loop.simulate_preset("paper-case3", T=pc_horizon)
    t_pc = (time.perf_counter() - t0) * scenario.sim.T / pc_horizon

    rates = machine_rates()
    steps = scenario.sim.steps
    flops = FLOPS_PER_STEP * steps
    limit_theoretical = flops / rates["theoretical_fma_flops_per_s"]
    limit_fma = flops / rates["fma_flops_per_s"]
    limit_roofline = flops / rates["dot_flops_per_s"] + TRANSCENDENTALS_PER_STEP * steps * rates["exp_seconds"]
    out = {
        "machine": {"processor": platform.processor() or platform.machine(), "python": platform.python_version(),
                    "numba": numba.__version__, "numpy": np.__version__, **rates},
        "steps": steps, "flops_per_step": FLOPS_PER_STEP, "transcendentals_per_step": TRANSCENDENTALS_PER_STEP,
        "fuzzyftc_simulate_s": t_sim, "fuzzyftc_simulate_median_s": t_sim_median, "fuzzyftc_kernel_metrics_only_s": t_kernel,
        "numpy_loop_s": t_numpy, "numpy_loop_horizon_s": horizon, "numpy_max_state_difference": diff,
        "python_control_s": t_pc, "python_control_horizon_s": pc_horizon,
        "speedup_vs_numpy": t_numpy / t_sim, "speedup_vs_python_control": t_pc / t_sim,
        "limit_theoretical_s": limit_theoretical, "limit_fma_s": limit_fma, "limit_roofline_s": limit_roofline,
        "kernel_over_theoretical_limit": t_kernel / limit_theoretical,
        "kernel_over_fma_limit": t_kernel / limit_fma, "kernel_over_roofline_limit": t_kernel / limit_roofline,
    }
    rows = [
        ("fuzzyftc simulate (full trajectory)", t_sim, ""),
        ("fuzzyftc kernel, metrics only", t_kernel, ""),
        (f"NumPy loop{' (scaled from %g s)' % horizon if quick else ''}", t_numpy, f"{t_numpy / t_sim:.0f}x slower"),
        (f"python-control input_output_response{' (scaled from %g s)' % pc_horizon if quick else ''}", t_pc,
         f"{t_pc / t_sim:.0f}x slower"),
        ("arithmetic limit: flops at the theoretical FMA peak", limit_theoretical,
         f"kernel at {t_kernel / limit_theoretical:.1f}x"),
        ("arithmetic limit: flops at the measured array-FMA rate", limit_fma, f"kernel at {t_kernel / limit_fma:.1f}x"),
        ("arithmetic limit: L1 dot-product rate + exp", limit_roofline, f"kernel at {t_kernel / limit_roofline:.1f}x"),
    ]
    print(f"paper-case3, {steps} steps of dt = {scenario.sim.dt}; {FLOPS_PER_STEP} flops and "
          f"{TRANSCENDENTALS_PER_STEP} exp/sin/cos per step")
    print(f"{'':58s} {'time [ms]':>12s}")
    for name, seconds, note in rows:
        print(f"{name:58s} {seconds * 1e3:12.2f}   {note}")
    print(f"max |x_numpy - x_fuzzyftc| = {diff:.2e}")
    print(f"machine: theoretical FMA peak {rates['theoretical_fma_flops_per_s'] / 1e9:.1f} GFLOP/s, measured array FMA "
          f"{rates['fma_flops_per_s'] / 1e9:.1f} GFLOP/s, dot {rates['dot_flops_per_s'] / 1e9:.1f} GFLOP/s, "
          f"exp {rates['exp_seconds'] * 1e9:.1f} ns")
    save("single_run", out, quick)
    return out


if __name__ == "__main__":
    main(quick="--quick" in sys.argv)

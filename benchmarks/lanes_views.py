"""What the per-run part of the lanes loop pays for its views, measured apart.

`simulation/lanes.py` advances 8 runs together; for each stage and run it makes views of that
run's structures (`lane_view` of the work arrays, the loop's inputs, the metrics and the plant's
arrays: about 60 arrays) and calls the single-run helpers on them. docs/performance.md suspected
these views of the lanes path's slowness without measuring them. This script times, on a real
group of 8 paper-case3 runs:

- the views alone, made as the loop makes them (per step: 4 stages x 8 runs x 6 views), each
  array of each view read once so that none is optimised away;
- the same views made once per run before the time loop, then only read;
- the whole lanes loop and the single-run loop, per run.

    python benchmarks/lanes_views.py

Writes benchmarks/results/lanes_views.json.
"""

from __future__ import annotations

import sys
import time

import numba
import numpy as np
from results_io import save

import fuzzyftc
from fuzzyftc.fuzzy.lanes import LANES
from fuzzyftc.simulation.engine import compile_scenario, run_compiled
from fuzzyftc.simulation.lanes import LanesControl, lanes_arguments, lanes_kernel_for
from fuzzyftc.numba_internals import lane_view, unmanaged


def _terms(value, path: str, lane_axis: bool) -> list[str]:
    """Expressions that read the first element of every array of ``value`` (a stacked structure):
    through a view when ``lane_axis`` is False (the view has lost the run axis), else directly."""
    if isinstance(value, tuple):
        return [t for name in value._fields for t in _terms(getattr(value, name), f"{path}.{name}", lane_axis)]
    if not isinstance(value, np.ndarray) or 0 in value.shape:
        return []
    index = ["0"] * (value.ndim if lane_axis else value.ndim - 1)
    return [f"{path}[{', '.join(index)}]" if index else path]


def reader(structure, lane_axis: bool):
    """A compiled function that sums the first element of every array of ``structure``'s type
    (generated from the structure's fields, so that each array is read and none optimised away)."""
    terms = _terms(structure, "s", lane_axis)
    namespace: dict = {}
    exec(f"def read(s):\n    return 0.0 + " + " + ".join(f"{t} * 1.0" for t in terms) + "\n", namespace)
    return numba.njit(inline="always")(namespace["read"])


def timed_loops(plant_arrays, loop, work, metrics):
    """Two compiled loops over ``steps``: with views as ``lanes_loop`` makes them (per step and
    stage, two passes over the runs), and with the same reads of the stacked arrays, no view."""
    read_w, read_l, read_m, read_p = (reader(x, False) for x in (work, loop, metrics, plant_arrays))
    stacked_w, stacked_l, stacked_m, stacked_p = (reader(x, True) for x in (work, loop, metrics, plant_arrays))

    @numba.njit
    def views_per_stage(plant_arrays, loop, work, metrics, steps):
        plant_arrays, loop, work, metrics = (unmanaged(plant_arrays), unmanaged(loop), unmanaged(work),
                                             unmanaged(metrics))
        total = 0.0
        for k in range(steps + 1):
            for stage in range(4):
                for v in range(LANES):
                    wk, lp = lane_view(work, v), lane_view(loop, v)
                    total += read_w(wk) + read_l(lp)
                for v in range(LANES):
                    wk, lp, ms = lane_view(work, v), lane_view(loop, v), lane_view(metrics, v)
                    pa = lane_view(plant_arrays, v)
                    total += read_w(wk) + read_l(lp) + read_m(ms) + read_p(pa)
        return total

    @numba.njit
    def reads_only(plant_arrays, loop, work, metrics, steps):
        plant_arrays, loop, work, metrics = (unmanaged(plant_arrays), unmanaged(loop), unmanaged(work),
                                             unmanaged(metrics))
        total = 0.0
        for k in range(steps + 1):
            for stage in range(4):
                for v in range(LANES):
                    total += stacked_w(work) + stacked_l(loop)
                for v in range(LANES):
                    total += stacked_w(work) + stacked_l(loop) + stacked_m(metrics) + stacked_p(plant_arrays)
        return total

    return views_per_stage, reads_only


def best_of(function, repeats):
    best = float("inf")
    for _ in range(repeats):
        t0 = time.perf_counter()
        function()
        best = min(best, time.perf_counter() - t0)
    return best


def main(repeats: int = 7) -> dict:
    base = fuzzyftc.load_scenario("paper-case3")
    scenarios = [base.model_copy(update={"seed": i}) for i in range(LANES)]
    compiled = [compile_scenario(s) for s in scenarios]
    steps = compiled[0].steps
    control = LanesControl()
    kernel = lanes_kernel_for(type(compiled[0].controller))

    def lanes_run():
        arguments = lanes_arguments([compile_scenario(s) for s in scenarios], control.status, "compiled")
        control.status[:] = 0.0
        kernel(*arguments)

    lanes_run()
    # the stacked structures of the loop: plant arrays, loop inputs, work, metrics
    arguments = lanes_arguments(compiled, control.status, "compiled")
    plant_arrays, loop, work, metrics = arguments[2], arguments[5], arguments[6], arguments[7]
    views_per_stage, reads_only = timed_loops(plant_arrays, loop, work, metrics)
    views_per_stage(plant_arrays, loop, work, metrics, 1)
    reads_only(plant_arrays, loop, work, metrics, 1)
    single = compile_scenario(base)
    run_compiled(single, 0, expressions="compiled")
    out = {
        "views per stage [ms per run]": best_of(lambda: views_per_stage(plant_arrays, loop, work, metrics, steps),
                                                repeats) / LANES * 1e3,
        "reads without views [ms per run]": best_of(lambda: reads_only(plant_arrays, loop, work, metrics, steps),
                                                    repeats) / LANES * 1e3,
        "whole lanes loop [ms per run]": best_of(lanes_run, repeats) / LANES * 1e3,
        "single-run loop [ms per run]": best_of(lambda: run_compiled(single, 0, expressions="compiled"), repeats) * 1e3,
    }
    for name, value in out.items():
        print(f"{name:36s} {value:7.2f}")
    save("lanes_views", out, False)
    return out


if __name__ == "__main__":
    main(int(sys.argv[1]) if len(sys.argv) > 1 else 7)

"""The five controllers on the paper's three cases under the same actuator limit, as a table.

Every controller runs with its defaults (``fuzzyftc controllers`` lists them; none is tuned here,
that is what ``fuzzyftc tune`` is for), on the same scenario, faults, disturbance and seed, with
``[actuator] limit = 50`` N·m. Prints a Markdown table: worst-output tracking RMSE over the run,
worst peak |e| after the fault onset, worst peak commanded |u|, worst chattering (total variation
of u per second), and the time per run.

    python examples/compare_controllers.py [LIMIT]
"""

import sys
import time

import fuzzyftc
from fuzzyftc.simulation.engine import compile_scenario, run_compiled

KINDS = ("daffttc", "adaptive-fuzzy", "pid", "smc", "computed-torque")
CASES = ("paper-case1", "paper-case2", "paper-case3")


def worst(metrics, group, key):
    values = [v[key] for v in metrics[group].values() if v.get(key) is not None]
    return max(values) if values else None


def main(limit: float = 50.0) -> list[dict]:
    rows = []
    for case in CASES:
        for kind in KINDS:
            scenario = fuzzyftc.load_scenario(case, {"controller.kind": kind, "actuator.limit": limit})
            compiled = compile_scenario(scenario)
            result = run_compiled(compiled, 1)  # the first run of a kind compiles its loop
            start = time.perf_counter()
            run_compiled(compiled, 0)
            seconds = time.perf_counter() - start
            m = result.metrics()
            rows.append({"case": case, "controller": kind, "bounded": m["bounded"],
                         "rmse": worst(m, "outputs", "rmse"), "peak_after_fault": worst(m, "outputs", "peak_after_fault"),
                         "u_peak": worst(m, "inputs", "u_peak"), "chattering": worst(m, "inputs", "chattering"),
                         "saturated_time": worst(m, "inputs", "saturated_time"), "ms_per_run": seconds * 1e3})
    return rows


def markdown(rows, limit) -> str:
    def fmt(value, spec):
        return "—" if value is None else format(value, spec)

    lines = [f"Actuator limit {limit:g} N·m; worst of the two outputs/inputs.", "",
             "| case | controller | bounded | rmse [rad] | peak after fault [rad] | u peak [N·m] | "
             "chattering [N·m/s] | saturated [s] | ms per run |",
             "|---|---|---|---|---|---|---|---|---|"]
    for r in rows:
        lines.append(f"| {r['case']} | {r['controller']} | {'yes' if r['bounded'] else 'no'} | {fmt(r['rmse'], '.4f')} "
                     f"| {fmt(r['peak_after_fault'], '.3f')} | {fmt(r['u_peak'], '.1f')} | {fmt(r['chattering'], '.1f')} "
                     f"| {fmt(r['saturated_time'], '.2f')} | {r['ms_per_run']:.2f} |")
    return "\n".join(lines)


if __name__ == "__main__":
    limit = float(sys.argv[1]) if len(sys.argv) > 1 else 50.0
    print(markdown(main(limit), limit))

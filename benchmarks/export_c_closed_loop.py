"""The exported C controllers in closed loop with the simulated plant, against the kernel's own
sampled mode: the largest differences for every kind on the three paper cases over the papers'
20 s (docs/export_c.md). Beside them, the loop's own sensitivity to rounding: the kernel against
itself with x11(0) moved by one unit in the last place; where that grows to the size of the
trajectory, so must any difference in the last bit between two implementations. Writes
benchmarks/results/export_c_closed_loop.json.

    python benchmarks/export_c_closed_loop.py            # 5 kinds x 3 cases, T = 20 s
    python benchmarks/export_c_closed_loop.py --quick    # T = 1 s
"""

from __future__ import annotations

import sys
import tempfile
from pathlib import Path

HERE = Path(__file__).parent
sys.path.insert(0, str(HERE))

from results_io import save  # noqa: E402

import fuzzyftc  # noqa: E402
from fuzzyftc.export.closed_loop import closed_loop_check, one_ulp_sensitivity  # noqa: E402

KINDS = {"daffttc": {}, "adaptive-fuzzy": {}, "pid": {}, "smc": {}, "smc, tanh": {"controller.switching": "tanh"},
         "computed-torque": {}}
CASES = ("paper-case1", "paper-case2", "paper-case3")


def main(quick: bool = False):
    rows = []
    print(f"{'kind':16s} {'case':12s} {'samples':>7s} {'max |x_C - x|':>14s} {'max |u_C - u|':>14s} "
          f"{'max |uf_C - uf|':>15s} {'1 ulp: max |dx|':>16s} {'> 1e-9 from':>12s}")
    with tempfile.TemporaryDirectory() as work:
        for kind, options in KINDS.items():
            for case in CASES:
                sc = fuzzyftc.load_scenario(case, {"controller.kind": kind.split(",")[0], **options,
                                                   **({"sim.T": 1.0} if quick else {})})
                r = closed_loop_check(sc, Path(work) / f"{kind}-{case}".replace(", ", "-"))
                ulp, since = one_ulp_sensitivity(r.scenario_used)
                rows.append({"kind": kind, "case": case, "samples": r.samples, "state": r.max_state_difference,
                             "command": r.max_command_difference, "applied": r.max_applied_difference,
                             "one_ulp_state": ulp, "one_ulp_beyond_1e-9_from": since})
                print(f"{kind:16s} {case:12s} {r.samples:7d} {r.max_state_difference:14.3g} "
                      f"{r.max_command_difference:14.3g} {r.max_applied_difference:15.3g} {ulp:16.3g} "
                      f"{since:11.2f}s")
    worst = max(max(r["state"], r["command"], r["applied"]) for r in rows)
    print(f"\nlargest difference over all: {worst:.3g}")
    save("export_c_closed_loop", {"quick": quick, "rows": rows, "largest": worst}, quick)
    return rows


if __name__ == "__main__":
    main("--quick" in sys.argv)

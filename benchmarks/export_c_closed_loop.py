"""The exported C controllers in closed loop with the simulated plant, against the kernel's own
sampled mode: the largest differences for every kind on the three paper cases over the papers'
20 s (docs/export_c.md). Writes benchmarks/results/export_c_closed_loop.json.

    python benchmarks/export_c_closed_loop.py            # 5 kinds x 3 cases, T = 20 s
    python benchmarks/export_c_closed_loop.py --quick    # T = 2 s
"""

from __future__ import annotations

import sys
import tempfile
from pathlib import Path

HERE = Path(__file__).parent
sys.path.insert(0, str(HERE))

from results_io import save  # noqa: E402

import fuzzyftc  # noqa: E402
from fuzzyftc.export.closed_loop import closed_loop_check  # noqa: E402

KINDS = ("daffttc", "adaptive-fuzzy", "pid", "smc", "computed-torque")
CASES = ("paper-case1", "paper-case2", "paper-case3")


def main(quick: bool = False):
    rows = []
    print(f"{'kind':16s} {'case':12s} {'samples':>7s} {'max |x_C - x|':>14s} {'max |u_C - u|':>14s} "
          f"{'max |uf_C - uf|':>15s}")
    with tempfile.TemporaryDirectory() as work:
        for kind in KINDS:
            for case in CASES:
                sc = fuzzyftc.load_scenario(case, {"controller.kind": kind, **({"sim.T": 2.0} if quick else {})})
                r = closed_loop_check(sc, Path(work) / f"{kind}-{case}")
                rows.append({"kind": kind, "case": case, "samples": r.samples, "state": r.max_state_difference,
                             "command": r.max_command_difference, "applied": r.max_applied_difference})
                print(f"{kind:16s} {case:12s} {r.samples:7d} {r.max_state_difference:14.3g} "
                      f"{r.max_command_difference:14.3g} {r.max_applied_difference:15.3g}")
    worst = max(max(r["state"], r["command"], r["applied"]) for r in rows)
    print(f"\nlargest difference over all: {worst:.3g}")
    save("export_c_closed_loop", {"quick": quick, "rows": rows, "largest": worst}, quick)
    return rows


if __name__ == "__main__":
    main("--quick" in sys.argv)

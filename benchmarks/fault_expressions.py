"""What the fault expressions cost a run, interpreted and compiled (fuzzyftc.faults.compiled).

paper-case3 (Table 6: two expressions, a bias and a drift on both actuators) with the PID
controller, whose loop has no fuzzy arithmetic, and with DAFFTTC: the kernel alone, metrics only,
with the expressions interpreted, compiled, and with no faults at all; best of 25, two rounds.

    python benchmarks/fault_expressions.py

Writes benchmarks/results/fault_expressions.json.
"""

from __future__ import annotations

import time

from results_io import save

import fuzzyftc
from fuzzyftc.faults.compiled import compiled_function
from fuzzyftc.simulation.engine import compile_scenario, run_compiled


def best_ms(compiled, mode: str, repeats: int = 25) -> float:
    run_compiled(compiled, 0, expressions=mode)
    best = float("inf")
    for _ in range(repeats):
        t0 = time.perf_counter()
        run_compiled(compiled, 0, expressions=mode)
        best = min(best, time.perf_counter() - t0)
    return best * 1e3


def main() -> dict:
    out: dict = {}
    for kind in ("pid", "daffttc"):
        faulty = compile_scenario(fuzzyftc.load_scenario("paper-case3", {"controller.kind": kind}))
        healthy = compile_scenario(fuzzyftc.load_scenario("paper-case3", {"controller.kind": kind, "faults": []}))
        compiled_function(faulty.loop.programs)
        for round_ in range(2):
            row = {
                "interpreted_ms": best_ms(faulty, "interpreted"),
                "compiled_ms": best_ms(faulty, "compiled"),
                "no_faults_ms": best_ms(healthy, "interpreted"),
            }
            out[f"{kind}, round {round_ + 1}"] = row
            print(f"{kind:8s} round {round_ + 1}: expressions interpreted {row['interpreted_ms']:.2f} ms, "
                  f"compiled {row['compiled_ms']:.2f} ms, no faults {row['no_faults_ms']:.2f} ms", flush=True)
    save("fault_expressions", out, False)
    return out


if __name__ == "__main__":
    main()

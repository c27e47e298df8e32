"""Footprint of the exported C controller step (fuzzyftc export-c), for docs/export_c.md.

For DAFFTTC with 625 rules (paper-case3) and 81 rules (3 sets per input), and for the other
kinds on paper-case3: RAM of the state and the parameters, object code (``size`` at -O2, here
and for a Cortex-M7 if ``arm-none-eabi-gcc`` is installed), operations per step counted by the
instrumented build over the recorded trajectory, time per step of the -O2 build on this machine
(best of N replays of the whole trajectory), and the estimated cycles on two microcontrollers
(fuzzyftc.export.footprint.CYCLE_MODELS). Writes benchmarks/results/export_c_footprint.json.

    python benchmarks/export_c_footprint.py            # about half a minute
    python benchmarks/export_c_footprint.py --quick    # DAFFTTC only, 1 s trajectories, 2 repeats (CI smoke)
"""

from __future__ import annotations

import dataclasses
import platform
import sys
import tempfile
from pathlib import Path

HERE = Path(__file__).parent
sys.path.insert(0, str(HERE))

from results_io import save  # noqa: E402

import fuzzyftc  # noqa: E402
from fuzzyftc.export.footprint import CYCLE_MODELS, measure  # noqa: E402

CONFIGURATIONS = {
    "daffttc, 625 rules": ("paper-case3", {}),
    "daffttc, 81 rules": ("paper-case3", {"fuzzy.centers": [-3.5, 0.0, 3.5]}),
    "adaptive-fuzzy, 625 rules": ("paper-case3", {"controller.kind": "adaptive-fuzzy"}),
    "pid": ("paper-case3", {"controller.kind": "pid"}),
    "smc": ("paper-case3", {"controller.kind": "smc"}),
    "computed-torque": ("paper-case3", {"controller.kind": "computed-torque"}),
}


def main(quick: bool = False):
    rows = {}
    with tempfile.TemporaryDirectory() as work:
        for label, (case, overrides) in list(CONFIGURATIONS.items())[: 2 if quick else None]:
            sc = fuzzyftc.load_scenario(case, {**overrides, **({"sim.T": 1.0} if quick else {})})
            f = measure(sc, Path(work) / label.replace(" ", "_").replace(",", ""), repeats=2 if quick else 30)
            row = dataclasses.asdict(f)
            row["flops"] = f.flops
            row["transcendental"] = f.transcendental
            row["cycles"] = {name: f.cycles(model) for name, model in CYCLE_MODELS.items()}
            row["microseconds"] = {name: 1e6 * f.cycles(model) / model["clock_hz"]
                                   for name, model in CYCLE_MODELS.items()}
            rows[label] = row
    print(f"machine: {platform.machine()}, {platform.processor() or 'cpu'}; per step of the exported C (-O2)")
    print(f"{'configuration':28s} {'state B':>8s} {'params B':>8s} {'code B':>7s} {'M7 code':>8s} {'M7 image':>9s} "
          f"{'add':>6s} {'mul':>6s} {'div':>4s} {'calls':>22s} {'ns here':>8s} {'M7 us':>7s} {'M4F us':>7s}")
    m7, m4 = list(CYCLE_MODELS)
    for label, r in rows.items():
        ops = r["operations"]
        calls = ", ".join(f"{int(v) if v == int(v) else round(v, 2)} {k}" for k, v in r["transcendental"].items())
        arm = r["arm_object_size"]["code"] if r["arm_object_size"] else "-"
        image = r["arm_image_size"]["text"] if r["arm_image_size"] else "-"
        print(f"{label:28s} {r['state_bytes']:8d} {r['params_bytes']:8d} {r['object_size']['code']:7d} {arm!s:>8s} "
              f"{image!s:>9s} "
              f"{ops['add']:6.0f} {ops['mul']:6.0f} {ops['div']:4.0f} {calls:>22s} {r['ns_per_step']:8.0f} "
              f"{r['microseconds'][m7]:7.1f} {r['microseconds'][m4]:7.0f}")
    print(f"\nM7: {m7}; M4F: {m4} (cycle models in fuzzyftc/export/footprint.py)")
    path = save("export_c_footprint", {"machine": platform.machine(), "quick": quick, "rows": rows,
                                       "cycle_models": CYCLE_MODELS}, quick)
    print(f"written {path}")
    return rows


if __name__ == "__main__":
    main("--quick" in sys.argv)

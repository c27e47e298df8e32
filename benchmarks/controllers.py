"""Every controller kind on paper-case3, and DAFFTTC against the version before controllers were
components, side by side in one run.

Prints a table and writes benchmarks/results/controllers.json:

- the kernel's time per run (metrics only, one thread) of paper-case3 with each controller kind,
  without and with an actuator limit of 50 N·m, best of N;
- ``daffttc`` against the loop of the previous version (git revision ``BASELINE``, the last one in
  which the DAFFTTC law was written into the loop), extracted into a temporary folder and run in
  a subprocess; the two are timed in alternating rounds, so that the machine's noise falls on both.

    python benchmarks/controllers.py            # about two minutes (the baseline compiles once)
    python benchmarks/controllers.py --quick    # fewer repeats, for the test suite
"""

from __future__ import annotations

import subprocess
import sys
import tarfile
import tempfile
import time
from io import BytesIO
from pathlib import Path


HERE = Path(__file__).parent
sys.path.insert(0, str(HERE))

from results_io import save  # noqa: E402

import fuzzyftc  # noqa: E402
from fuzzyftc.simulation.engine import compile_scenario, run_compiled  # noqa: E402

BASELINE = "6cc62ea"  # the loop with the DAFFTTC law written into it (before issue 6)
KINDS = ("daffttc", "adaptive-fuzzy", "pid", "smc", "computed-torque")

# a long-lived timing process: it imports fuzzyftc from the folder it is given, compiles
# paper-case3 once, then answers each line "N" with the best of N kernel runs in seconds
WORKER = r"""
import sys, time
sys.path.insert(0, sys.argv[1])
import fuzzyftc
from fuzzyftc.simulation.engine import compile_scenario, run_compiled
assert fuzzyftc.__file__.startswith(sys.argv[1]), fuzzyftc.__file__
compiled = compile_scenario(fuzzyftc.load_scenario("paper-case3"))
run_compiled(compiled, 0)
print("ready", flush=True)
for line in sys.stdin:
    best = float("inf")
    for _ in range(int(line)):
        t0 = time.perf_counter()
        run_compiled(compiled, 0)
        best = min(best, time.perf_counter() - t0)
    print(best, flush=True)
"""


def best_time(compiled, repeats: int) -> float:
    best = float("inf")
    for _ in range(repeats):
        t0 = time.perf_counter()
        run_compiled(compiled, 0)
        best = min(best, time.perf_counter() - t0)
    return best


def extract(revision: str, folder: Path) -> Path:
    archive = subprocess.run(["git", "-C", str(HERE.parent), "archive", revision, "src"], capture_output=True,
                             check=True).stdout
    with tarfile.open(fileobj=BytesIO(archive)) as tar:
        tar.extractall(folder, filter="data")
    return folder / "src"


def main(quick: bool = False) -> dict:
    repeats, rounds = (3, 2) if quick else (10, 5)
    scenario = fuzzyftc.load_scenario("paper-case3")
    rows = []
    for kind in KINDS:
        times = {}
        for label, overrides in (("no limit", {}), ("limit 50", {"actuator.limit": 50.0})):
            compiled = compile_scenario(fuzzyftc.load_scenario("paper-case3", {"controller.kind": kind, **overrides}))
            run_compiled(compiled, 0)  # compile or load the loop of this kind
            times[label] = best_time(compiled, repeats)
        rows.append({"kind": kind, "ms_per_run": times["no limit"] * 1e3, "ms_per_run_limited": times["limit 50"] * 1e3})

    with tempfile.TemporaryDirectory() as tmp:
        old_src = extract(BASELINE, Path(tmp))
        worker = subprocess.Popen([sys.executable, "-c", WORKER, str(old_src)], stdin=subprocess.PIPE,
                                  stdout=subprocess.PIPE, text=True)
        assert worker.stdout.readline().strip() == "ready"
        compiled = compile_scenario(scenario)
        run_compiled(compiled, 0)
        new, old = [], []
        for _ in range(rounds):
            worker.stdin.write(f"{repeats}\n")
            worker.stdin.flush()
            old.append(float(worker.stdout.readline()))
            new.append(best_time(compiled, repeats))
        worker.stdin.close()
        worker.wait(timeout=60)
    comparison = {"baseline_revision": BASELINE, "daffttc_ms": min(new) * 1e3, "baseline_ms": min(old) * 1e3,
                  "ratio": min(new) / min(old), "rounds_ms": {"daffttc": [v * 1e3 for v in new],
                                                              "baseline": [v * 1e3 for v in old]}}

    print(f"paper-case3, kernel only, metrics only, one thread, best of {repeats}")
    print(f"{'controller':<18}{'ms per run':>12}{'with limit 50':>16}")
    for row in rows:
        print(f"{row['kind']:<18}{row['ms_per_run']:>12.2f}{row['ms_per_run_limited']:>16.2f}")
    print(f"\ndaffttc now {comparison['daffttc_ms']:.2f} ms against {comparison['baseline_ms']:.2f} ms before "
          f"controllers were components (revision {BASELINE}); ratio {comparison['ratio']:.3f} "
          f"(best of {rounds} alternating rounds of {repeats})")
    data = {"controllers": rows, "daffttc_against_baseline": comparison}
    save("controllers", data, quick)
    return data


if __name__ == "__main__":
    main("--quick" in sys.argv)

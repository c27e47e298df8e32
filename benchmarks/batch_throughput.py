"""Batch throughput of simulate_batch: runs per second for 1 and 2 threads, batch sizes 1 to 10,000,
each keep mode, with the peak memory of the process.

Every configuration runs in a fresh subprocess, so that its peak resident memory (ru_maxrss) is
its own. The scenarios are paper-case3 (20 s, dt = 0.01) with different seeds and fault
magnitudes; building them (pydantic validation) is timed apart from running them.

    python benchmarks/batch_throughput.py            # the full table (several minutes)
    python benchmarks/batch_throughput.py --quick    # small sizes only (CI smoke test)

Writes benchmarks/results/batch_throughput.json.
"""

from __future__ import annotations

import json
import resource
import subprocess
import sys
import time
from pathlib import Path

from results_io import save

HERE = Path(__file__).parent


def child(size: int, keep: str, workers: int) -> dict:
    import fuzzyftc

    t0 = time.perf_counter()
    base = fuzzyftc.load_scenario("paper-case3")
    # copies that differ in the seed and a fault magnitude (model_copy: no validation per run, the
    # values are valid by construction)
    scenarios = [base.model_copy(update={"seed": i, "faults": [
        f.model_copy(update={"value": 3.0 + 0.001 * i}) if f.kind == "bias" else f for f in base.faults]})
        for i in range(size)]
    build = time.perf_counter() - t0
    fuzzyftc.simulate_batch(scenarios[:1], keep="metrics")  # load the compiled kernel
    rss_before = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024
    t0 = time.perf_counter()
    results = fuzzyftc.simulate_batch(scenarios, keep=keep, decimate=10, workers=workers)
    elapsed = time.perf_counter() - t0
    assert len(results) == size and not any(r.diverged for r in results)
    peak = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024
    return {"size": size, "keep": keep, "workers": workers, "seconds": elapsed, "runs_per_second": size / elapsed,
            "build_seconds": build, "peak_rss_mb": peak, "rss_before_batch_mb": rss_before}


def main(quick: bool = False) -> list[dict]:
    sizes = (1, 10) if quick else (1, 10, 100, 1000, 10_000)
    rows = []
    for keep in ("metrics", "decimated", "full"):
        for size in sizes:
            if keep == "full" and size > 1000 and not quick:
                continue  # 10,000 full trajectories are 4 GB; the 1000 row shows the per-run cost
            for workers in (1, 2):
                out = subprocess.run([sys.executable, __file__, "--child", str(size), keep, str(workers)],
                                     capture_output=True, text=True, check=True)
                row = json.loads(out.stdout.strip().splitlines()[-1])
                rows.append(row)
                print(f"{keep:9s} {size:6d} runs  {workers} thread{'s' if workers > 1 else ' '}  "
                      f"{row['runs_per_second']:8.1f} runs/s  {row['seconds']:8.2f} s  "
                      f"peak {row['peak_rss_mb']:7.0f} MB  (building the scenarios: {row['build_seconds']:.2f} s)",
                      flush=True)
    print("\nscaling, 2 threads over 1:")
    for keep in ("metrics", "decimated", "full"):
        for size in sizes:
            pair = [r for r in rows if r["keep"] == keep and r["size"] == size]
            if len(pair) == 2:
                print(f"  {keep:9s} {size:6d} runs: {pair[1]['runs_per_second'] / pair[0]['runs_per_second']:.2f}x")
    save("batch_throughput", rows, quick)
    return rows


if __name__ == "__main__":
    if "--child" in sys.argv:
        i = sys.argv.index("--child")
        print(json.dumps(child(int(sys.argv[i + 1]), sys.argv[i + 2], int(sys.argv[i + 3]))))
    else:
        main(quick="--quick" in sys.argv)

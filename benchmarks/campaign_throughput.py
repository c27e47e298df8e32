"""Campaign throughput against simulate_batch on the same runs, and the campaign's peak memory.

A metrics-only campaign of paper-case3 (20 s, dt = 0.01): a grid of 100 bias magnitudes
(``faults.0.value`` from 1 to 5) x replications, each run with its own seed. The same runs (the
same scenarios, built by the campaign's plan) go through ``fuzzyftc.simulate_batch(keep="metrics")``
on all cores in slices of 5,000; only the ``simulate_batch`` calls are timed, not the building of
their scenarios, while the campaign's time is everything from the first task to the last part on
disk (building each run's scenario, its rows, the Parquet parts, the manifest, Dask). Each
measurement runs in a fresh process; peak memory (ru_maxrss) is the client's and each worker's.

    python benchmarks/campaign_throughput.py            # 100,000 runs each way, and 10,000 (about 45 min)
    python benchmarks/campaign_throughput.py --quick    # a few hundred runs (CI smoke test)
    python benchmarks/campaign_throughput.py --memory-series   # only the client's memory against runs done
    python benchmarks/campaign_throughput.py --random-pair     # only the pair with a random axis, 10,000 runs

The memory series runs 50,000 runs of 0.1 s in chunks of 16 (3,125 parts, so that the per-chunk
bookkeeping dominates) and samples the client's resident memory every 5,000 runs: it shows
where the client's memory stops growing (Dask's scheduler, embedded in the client, keeps bounded
logs of the last 1,000 transitions and events, which fill in the first thousand chunks).

Writes benchmarks/results/campaign_throughput.json (campaign_memory_series.json).
"""

from __future__ import annotations

import json
import os
import resource
import shutil
import subprocess
import sys
import tempfile
import time
from pathlib import Path

from results_io import save

CAMPAIGN = """
[campaign]
name = "throughput"
base = "paper-case3"
seed = 2026
replications = {replications}
chunk = {chunk}
{random}
[[campaign.grid]]
key = "faults.0.value"
start = 1.0
stop = 5.0
num = 100
"""
RANDOM = """
[[campaign.random]]
key = "faults.1.rate"
distribution = "uniform"
low = 0.3
high = 1.1
"""
SLICE = 5000


def _plan(folder: Path, runs: int, chunk: int, random: bool):
    from fuzzyftc.campaigns import load_plan

    path = folder / "campaign.toml"
    path.write_text(CAMPAIGN.format(replications=runs // 100, chunk=chunk, random=RANDOM if random else ""))
    return load_plan(path)


def peak_mb() -> float:
    return resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024


def child_campaign(runs: int, chunk: int, random: bool) -> dict:
    """Run the campaign on a LocalCluster of one process per core, one thread each (what
    ``fuzzyftc campaign run`` starts), then ask each worker for its peak memory."""
    import logging

    from distributed import Client, LocalCluster

    from fuzzyftc.campaigns import run_campaign

    import fuzzyftc

    folder = Path(tempfile.mkdtemp(prefix="campaign-benchmark-"))
    try:
        plan = _plan(folder, runs, chunk, random)
        # compile the kernel into the disk cache if the sources changed, so that the workers
        # load it, as simulate_batch's warm-up does for the other side
        fuzzyftc.simulate_batch([plan.scenario(plan.run_point(0))], keep="metrics")
        with LocalCluster(n_workers=os.cpu_count(), threads_per_worker=1, processes=True,
                          silence_logs=logging.ERROR, dashboard_address=":0") as cluster, Client(cluster) as client:
            t0 = time.perf_counter()
            progress = run_campaign(plan, folder / "out", scheduler=cluster.scheduler_address)
            elapsed = time.perf_counter() - t0
            worker_peaks = sorted(client.run(peak_mb).values())
        assert progress.done_runs == runs and progress.failures == 0, progress
        parts = len(list((folder / "out" / "results").glob("part-*.parquet")))
        size = sum(p.stat().st_size for p in (folder / "out" / "results").glob("*")) / 2**20
    finally:
        shutil.rmtree(folder, ignore_errors=True)
    return {"what": "campaign", "runs": runs, "chunk": chunk, "random_axis": random, "seconds": elapsed,
            "runs_per_second": runs / elapsed, "client_peak_mb": peak_mb(), "worker_peak_mb": worker_peaks,
            "parts": parts, "results_mb": size}


def current_rss_mb() -> float:
    return int(Path("/proc/self/statm").read_text().split()[1]) * os.sysconf("SC_PAGE_SIZE") / 2**20


def child_memory_series(runs: int, every: int) -> dict:
    """The client's resident memory against runs done, for a campaign of many small chunks."""
    from fuzzyftc.campaigns import load_plan, run_campaign

    folder = Path(tempfile.mkdtemp(prefix="campaign-benchmark-"))
    samples = []
    try:
        path = folder / "campaign.toml"
        path.write_text(CAMPAIGN.format(replications=runs // 100, chunk=16, random="")
                        .replace("[[campaign.grid]]", 'set = { "sim.T" = 0.1 }\n[[campaign.grid]]'))
        plan = load_plan(path)
        start = time.perf_counter()

        def sample(progress, _):
            if not samples or progress.done_runs // every > samples[-1]["runs"] // every:
                samples.append({"runs": progress.done_runs, "rss_mb": current_rss_mb(),
                                "seconds": time.perf_counter() - start})

        run_campaign(plan, folder / "out", on_chunk=sample)
    finally:
        shutil.rmtree(folder, ignore_errors=True)
    return {"what": "memory series", "runs": runs, "chunk": 16, "samples": samples, "client_peak_mb": peak_mb()}


def child_batch(runs: int, random: bool) -> dict:
    """The same runs through simulate_batch on all cores (threads), in slices of SLICE."""
    import fuzzyftc

    folder = Path(tempfile.mkdtemp(prefix="campaign-benchmark-"))
    try:
        plan = _plan(folder, runs, 64, random)
    finally:
        shutil.rmtree(folder, ignore_errors=True)
    fuzzyftc.simulate_batch([plan.scenario(plan.run_point(0))], keep="metrics")  # load the compiled kernel
    build = simulate = 0.0
    for start in range(0, runs, SLICE):
        t0 = time.perf_counter()
        scenarios = [plan.scenario(plan.run_point(i)) for i in range(start, min(start + SLICE, runs))]
        t1 = time.perf_counter()
        results = fuzzyftc.simulate_batch(scenarios, keep="metrics")
        simulate += time.perf_counter() - t1
        build += t1 - t0
        assert not any(r.diverged for r in results)
    return {"what": "simulate_batch", "runs": runs, "random_axis": random, "seconds": simulate,
            "runs_per_second": runs / simulate, "build_seconds": build, "peak_mb": peak_mb(),
            "threads": os.cpu_count()}


def _child(*args) -> dict:
    out = subprocess.run([sys.executable, __file__, "--child", *map(str, args)], capture_output=True, text=True,
                         check=True)
    return json.loads(out.stdout.strip().splitlines()[-1])


def main(quick: bool = False) -> dict:
    large, small = (400, 200) if quick else (100_000, 10_000)
    rows = []

    def show(row):
        rows.append(row)
        extra = (f"client peak {row['client_peak_mb']:.0f} MB, workers {', '.join(f'{m:.0f}' for m in row['worker_peak_mb'])} MB, "
                 f"{row['parts']} parts" if row["what"] == "campaign" else
                 f"peak {row['peak_mb']:.0f} MB, building the scenarios {row['build_seconds']:.1f} s (not timed)")
        print(f"{row['what']:14s} {row['runs']:7d} runs{' + random axis' if row['random_axis'] else '':15s} "
              f"{row['runs_per_second']:7.1f} runs/s  {row['seconds']:7.1f} s  {extra}", flush=True)

    show(_child("batch", large, 0))
    show(_child("campaign", large, 64, 0))
    show(_child("campaign", small, 64, 0))
    show(_child("batch", small, 1))
    show(_child("campaign", small, 64, 1))
    batch, campaign = rows[0], rows[1]
    ratio = campaign["runs_per_second"] / batch["runs_per_second"]
    random_ratio = rows[4]["runs_per_second"] / rows[3]["runs_per_second"]
    print(f"\ncampaign over simulate_batch, {large:,} runs: {ratio:.3f} (target >= 0.90)")
    print(f"with a random axis (every run validated), {small:,} runs: {random_ratio:.3f}")
    print(f"campaign client peak memory: {rows[2]['client_peak_mb']:.0f} MB at {small:,} runs, "
          f"{campaign['client_peak_mb']:.0f} MB at {large:,}; workers "
          f"{max(rows[2]['worker_peak_mb']):.0f} MB and {max(campaign['worker_peak_mb']):.0f} MB")
    summary = {"rows": rows, "throughput_ratio": ratio, "throughput_ratio_random_axis": random_ratio,
               "memory_series": memory_series(quick)}
    save("campaign_throughput", summary, quick)
    return summary


def memory_series(quick: bool = False) -> dict:
    runs, every = (1000, 200) if quick else (50_000, 5000)
    series = _child("memory", runs, every)
    print("client memory against runs done: " + ", ".join(f"{s['runs']:,}: {s['rss_mb']:.0f} MB"
                                                          for s in series["samples"]), flush=True)
    return series


if __name__ == "__main__":
    if "--child" in sys.argv:
        i = sys.argv.index("--child")
        what, args = sys.argv[i + 1], [int(a) for a in sys.argv[i + 2:]]
        result = {"campaign": lambda: child_campaign(args[0], args[1], bool(args[2])),
                  "memory": lambda: child_memory_series(args[0], args[1]),
                  "batch": lambda: child_batch(args[0], bool(args[1]))}[what]()
        print(json.dumps(result))
    elif "--random-pair" in sys.argv:
        pair = [_child("batch", 10_000, 1), _child("campaign", 10_000, 64, 1)]
        print(json.dumps(pair, indent=1))
        print(f"campaign over simulate_batch with a random axis: {pair[1]['runs_per_second'] / pair[0]['runs_per_second']:.3f}")
        save("campaign_random_pair", pair, False)
    elif "--memory-series" in sys.argv:
        save("campaign_memory_series", memory_series(), False)
    else:
        main(quick="--quick" in sys.argv)

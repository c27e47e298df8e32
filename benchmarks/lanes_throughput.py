"""Issue 11's targets side by side, in one run: batch throughput of paper-case3 (metrics only) on 1
and 2 threads for the code before the issue, the per-run batch path and the lanes path; the
single-run kernel time before and after; the distance to the 512-bit arithmetic limit; the start
of a second `fuzzyftc run` and where its time goes.

"Before" is the package as it was before the issue's changes (:data:`BASELINES`: the commit the
issue started from, and the same code without fast-math reassociation), each extracted with
``git archive`` into a temporary folder and run in a child process with that folder first on
``sys.path`` (its kernel compiles there once, about a minute). Every configuration runs in a
fresh child process, interleaved, best of ``--repeats``.

    python benchmarks/lanes_throughput.py            # three rounds, about 8 minutes on 2 cores
    python benchmarks/lanes_throughput.py --quick    # fewer runs, no baseline (CI smoke test)

Writes benchmarks/results/lanes_throughput.json.
"""

from __future__ import annotations

import json
import os
import subprocess
import sys
import tempfile
import time
from pathlib import Path

from results_io import save

HERE = Path(__file__).parent
ROOT = HERE.parent
#: the code to compare with: the commit issue 11 started from (the kernel of docs/performance.md's
#: earlier sections, fast-math with reassociation), and main's fix of the cache determinism bug
#: (the same arithmetic with contraction only): the second isolates the cost of dropping reassociation
BASELINES = {"7c397c5": "before (reassoc)", "af07e77": "before, no reassoc"}
#: paper-case3 per RK4 step after the issue (see benchmarks/roofline.py for the count by part)
FLOPS_PER_STEP_AFTER = 28538
#: one core: 2 FMA units x 8 float64 lanes (512 bits) x 2 flops x 2.6 GHz
PEAK_512_PER_CORE = 2 * 8 * 2 * 2.6e9


def child_throughput(runs: int, workers: int, lanes: bool, repeats: int, expressions: str = "") -> dict:
    import fuzzyftc
    from fuzzyftc.simulation.engine import compile_scenario, run_compiled

    base = fuzzyftc.load_scenario("paper-case3")
    scenarios = [base.model_copy(update={"seed": i, "faults": [
        f.model_copy(update={"value": 3.0 + 0.001 * i}) if f.kind == "bias" else f for f in base.faults]})
        for i in range(runs)]
    options: dict = {"lanes": lanes} if lanes else {}  # the baselines' simulate_batch has neither option
    if expressions:
        options["expressions"] = expressions  # compiled: the warm-up batch below compiles them
    fuzzyftc.simulate_batch(scenarios[:8], keep="metrics", workers=1, **options)  # load the compiled kernel
    best = float("inf")
    for _ in range(repeats):
        t0 = time.perf_counter()
        results = fuzzyftc.simulate_batch(scenarios, keep="metrics", workers=workers, **options)
        best = min(best, time.perf_counter() - t0)
    assert not any(r.diverged for r in results)
    compiled = compile_scenario(base)
    single_options = {"expressions": expressions} if expressions else {}
    run_compiled(compiled, 0, **single_options)
    single = float("inf")
    for _ in range(15):
        t0 = time.perf_counter()
        run_compiled(compiled, 0, **single_options)
        single = min(single, time.perf_counter() - t0)
    rmse = results[0].metrics()["outputs"]["y1"]["rmse"]
    return {"runs": runs, "workers": workers, "lanes": lanes, "expressions": expressions or "interpreted",
            "seconds": best, "runs_per_second": runs / best,
            "single_kernel_s": single, "first_rmse_y1": rmse}


def run_child(args: list[str], pythonpath: str | None = None) -> dict:
    env = dict(os.environ)
    if pythonpath:
        env["PYTHONPATH"] = pythonpath + os.pathsep + env.get("PYTHONPATH", "")
    out = subprocess.run([sys.executable, __file__, "--child", *args], capture_output=True, text=True, env=env)
    if out.returncode != 0:
        raise RuntimeError(out.stderr[-2000:])
    return json.loads(out.stdout.strip().splitlines()[-1])


def extract_baseline(revision: str, folder: Path) -> str | None:
    """``src`` of ``revision`` in ``folder``; None without git or the revision."""
    try:
        archive = subprocess.run(["git", "-C", str(ROOT), "archive", revision, "src"], capture_output=True, check=True)
        subprocess.run(["tar", "-x", "-C", str(folder)], input=archive.stdout, check=True)
    except (OSError, subprocess.CalledProcessError):
        return None
    return str(folder / "src")


def start_time(folder: Path) -> dict:
    """Wall time of two `fuzzyftc run paper-case3` in new processes, and the phases of one more."""
    walls = []
    for i in range(3):
        t0 = time.perf_counter()
        subprocess.run([str(Path(sys.executable).with_name("fuzzyftc")), "run", "paper-case3", "--out",
                        str(folder / f"run{i}")], capture_output=True, check=True)
        walls.append(time.perf_counter() - t0)
    phases = run_child(["start-phases", str(folder / "phases")])
    return {"first_wall_s": walls[0], "second_wall_s": min(walls[1:]), "phases": phases}


def child_start_phases(out: str) -> dict:
    """What a `fuzzyftc run paper-case3` does, timed phase by phase in this fresh process."""
    marks = {}
    t0 = time.perf_counter()
    import fuzzyftc
    import fuzzyftc.cli
    marks["import fuzzyftc and its CLI"] = time.perf_counter() - t0
    t0 = time.perf_counter()
    sc = fuzzyftc.load_scenario("paper-case3")
    marks["load and validate the scenario"] = time.perf_counter() - t0
    t0 = time.perf_counter()
    result = fuzzyftc.simulate(sc)
    marks["simulate (load the cached kernel, run)"] = time.perf_counter() - t0
    t0 = time.perf_counter()
    result2 = fuzzyftc.simulate(sc)
    marks["  of which the run itself (a second simulate)"] = time.perf_counter() - t0
    from fuzzyftc.outputs import write_run

    t0 = time.perf_counter()
    import matplotlib.pyplot  # noqa: F401
    import pyarrow.parquet  # noqa: F401
    marks["import pyarrow, matplotlib"] = time.perf_counter() - t0
    folder = Path(out)
    folder.mkdir(parents=True, exist_ok=True)
    t0 = time.perf_counter()
    write_run(result2, folder, trajectory=True)
    marks["write the files and the figure"] = time.perf_counter() - t0
    assert result.metrics() == result2.metrics()
    return marks


def main(quick: bool = False, repeats: int = 3, rounds: int = 3) -> dict:
    runs = 16 if quick else 128
    repeats = 1 if quick else repeats
    rounds = 1 if quick else rounds
    out: dict = {"runs": runs, "repeats": repeats, "rounds": rounds, "baselines": {} if quick else BASELINES, "rows": []}
    with tempfile.TemporaryDirectory() as tmp:
        paths = {"after": None}
        for revision, label in ({} if quick else BASELINES).items():
            folder = Path(tmp) / revision
            folder.mkdir()
            paths[label] = extract_baseline(revision, folder)
            if paths[label] is None:
                print(f"baseline {revision}: not available (no git checkout); not measured")
                del paths[label]
        # after: one run per call with the fault expressions interpreted and compiled, and the lanes
        configs = [(label, False, "") for label in paths if label != "after"] + [
            ("after", False, "interpreted"), ("after", False, "compiled"), ("after", True, "compiled")]
        # rounds over every configuration, the best of each kept: the machine's load changes
        # between configurations, and a round measures all of them under nearly the same load
        best: dict = {}
        for round_ in range(rounds):
            for workers in (1, 2):
                for label, lanes, expressions in configs:
                    row = run_child(["throughput", str(runs), str(workers), str(int(lanes)), str(repeats),
                                     expressions], paths[label])
                    row["code"], row["round"] = label, round_
                    key = (label, lanes, expressions, workers)
                    if key not in best or row["runs_per_second"] > best[key]["runs_per_second"]:
                        best[key] = row
                    print(f"round {round_ + 1}  {label:18s} {'lanes  ' if lanes else 'per-run'} "
                          f"{row['expressions']:11s} {workers} thread{'s' if workers > 1 else ' '}: "
                          f"{row['runs_per_second']:7.1f} runs/s   "
                          f"single run (kernel) {row['single_kernel_s'] * 1e3:.2f} ms",
                          flush=True)
        out["rows"] = list(best.values())
        out["start"] = start_time(Path(tmp))
    rows = out["rows"]
    print("\nbest of the rounds:")
    for r in rows:
        print(f"  {r['code']:18s} {'lanes  ' if r['lanes'] else 'per-run'} {r['expressions']:11s} "
              f"{r['workers']} thread{'s' if r['workers'] > 1 else ' '}: {r['runs_per_second']:7.1f} runs/s")

    def rate(code, lanes, workers, expressions="compiled"):
        match = [r["runs_per_second"] for r in rows if r["code"] == code and r["lanes"] == lanes
                 and r["workers"] == workers and (code != "after" or r["expressions"] == expressions)]
        return match[0] if match else None

    limit = 2 * PEAK_512_PER_CORE / (FLOPS_PER_STEP_AFTER * 2000)
    best_after = max(rate("after", False, 2), rate("after", True, 2), rate("after", False, 2, "interpreted"))
    out["limit_512_runs_per_second_2_cores"] = limit
    out["distance_to_512_limit"] = limit / best_after
    print(f"\n512-bit arithmetic limit on 2 cores: {limit:.0f} runs/s ({FLOPS_PER_STEP_AFTER} flops per step at "
          f"{PEAK_512_PER_CORE / 1e9:.1f} GFLOP/s per core); the best batch path is {limit / best_after:.1f}x below it")
    for label in BASELINES.values():
        before = rate(label, False, 2)
        if not before:
            continue
        for lanes, expressions in ((False, "interpreted"), (False, "compiled"), (True, "compiled")):
            ratio = rate("after", lanes, 2, expressions) / before
            path = f"{'lanes' if lanes else 'per_run'}_{expressions}"
            out[f"speedup_{path}_2_threads_over_{label}"] = ratio
            print(f"2 threads, {path} over {label}: {ratio:.2f}x (target >= 3x)")
    singles = {f"{r['code']} ({r['expressions']})": r["single_kernel_s"] for r in rows
               if r["workers"] == 1 and not r["lanes"]}
    print("single run (kernel, metrics only): " + ", ".join(f"{code} {s * 1e3:.2f} ms" for code, s in singles.items()))
    start = out["start"]
    print(f"`fuzzyftc run paper-case3`: first {start['first_wall_s']:.2f} s, second {start['second_wall_s']:.2f} s "
          "(target < 2 s); in one more process:")
    for phase, seconds in start["phases"].items():
        print(f"  {phase:48s} {seconds:6.2f} s")
    save("lanes_throughput", out, quick)
    return out


if __name__ == "__main__":
    if "--child" in sys.argv:
        i = sys.argv.index("--child")
        what = sys.argv[i + 1]
        if what == "throughput":
            n, w, lanes, rep = (int(a) for a in sys.argv[i + 2: i + 6])
            expressions = sys.argv[i + 6] if len(sys.argv) > i + 6 else ""
            print(json.dumps(child_throughput(n, w, bool(lanes), rep, expressions)))
        else:
            print(json.dumps(child_start_phases(sys.argv[i + 2])))
    else:
        main(quick="--quick" in sys.argv)

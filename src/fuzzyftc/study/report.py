"""What a study writes into its folder, and its ``report.html``.

``study.db`` (the Optuna studies, one per controller and tuning seed), ``best/<controller>.toml``
(the controller as tuned with the first tuning seed under the constraints, on the base scenario:
``fuzzyftc run`` runs it) and ``best/<controller>-seed-<s>.toml`` for every seed,
``trials/<controller>-seed-<s>.csv``, ``test_runs.csv`` (one row per controller, tuning seed,
choice and test run), ``front_runs.csv`` (the Pareto candidates on the test set),
``summary.json`` (every table of the report, the verdict, the machine and versions, wall times
and peak memory) and ``report.html`` with its figures embedded (also in ``figures/``).
"""

from __future__ import annotations

import json
import platform
import resource
from html import escape
from pathlib import Path

import numpy as np

from ..campaigns.storage import package_versions, write_atomic
from ..metrics import to_json_ready
from ..report.html import STYLE, _fmt, _img, _table
from ..scenarios import dump_scenario
from .figures import plot_front, plot_magnitudes, plot_pareto, plot_seed_spread, plot_sets, plot_trajectories
from .result import StudyResult, pareto_axes
from .stats import (
    deployability,
    edge_sentences,
    group_winners,
    metric_label,
    paired_comparison,
    per_run,
    per_set,
    present_metrics,
    rankings,
    verdict,
)


def _trial_values(study, x: str, y: str, failure: float):
    """The completed trials' ``x`` and ``y`` (as scored); a trial with a failed run (valued
    ``failure``) as NaN."""
    from ..tuning.tuner import completed_trials, trial_scores

    trials = completed_trials(study)
    xs = np.array([float(trial_scores(t).get(x, np.nan)) for t in trials])
    ys = np.array([float(trial_scores(t).get(y, np.nan)) for t in trials])
    failed = (xs >= failure) | (ys >= failure)
    return np.where(failed, np.nan, xs), np.where(failed, np.nan, ys)


def representative(result: StudyResult):
    """Full trajectories of every controller, as tuned with the first tuning seed under the
    constraints, on the first seed of the report's test set."""
    from ..scenarios.loader import validate_scenario
    from ..simulation import simulate_batch

    plan = result.plan
    names = list(dict.fromkeys(run.set for run in plan.test_runs))
    chosen = plan.spec.trajectory or names[len(names) // 2]
    index = next(j for j, run in enumerate(plan.test_runs) if run.set == chosen)
    first = plan.seeds[0]
    scenarios = [
        validate_scenario(plan.test_raws(name, result.best[name][first])[index], f"{name} on {chosen}")
        for name in plan.problems
    ]
    return plan.test_runs[index], dict(zip(plan.problems, simulate_batch(scenarios, keep="full")))


def machine() -> dict:
    """The CPU the kernels were compiled for (LLVM's host CPU and its vector features) and the
    versions of the libraries a study's numbers depend on: what may differ across machines."""
    import llvmlite.binding as llvm

    model = platform.processor() or ""
    try:
        for line in Path("/proc/cpuinfo").read_text().splitlines():
            if line.startswith("model name"):
                model = line.split(":", 1)[1].strip()
                break
    except OSError:
        pass
    features = sorted(f[1:] for f in llvm.get_host_cpu_features().flatten().split(",") if f.startswith("+"))
    vector = [f for f in features if f.startswith(("avx", "sse", "fma", "neon", "sve"))]
    from importlib import metadata

    versions = package_versions()
    for name in ("optuna", "llvmlite", "scipy"):
        try:
            versions[name] = metadata.version(name)
        except metadata.PackageNotFoundError:  # pragma: no cover
            versions[name] = "not installed"
    return {
        "cpu": model,
        "llvm_cpu": llvm.get_host_cpu_name(),
        "vector_features": vector,
        "machine": platform.machine(),
        "system": platform.system(),
        "versions": versions,
    }


def peak_memory_mb() -> dict:
    """Peak resident memory of this process and of its largest finished child (the Dask workers), MB."""
    factor = 1 / 1024 if platform.system() != "Darwin" else 1 / 1024**2  # kB on Linux, bytes on macOS
    return {
        "main": resource.getrusage(resource.RUSAGE_SELF).ru_maxrss * factor,
        "largest_worker": resource.getrusage(resource.RUSAGE_CHILDREN).ru_maxrss * factor,
    }


def write_study(result: StudyResult, out: Path, wall_seconds: float) -> dict:
    """Write the study's files into ``out`` and return its summary."""
    from ..tuning.files import trials_frame
    from ..tuning.tuner import completed_trials, feasible_trials

    plan, spec = result.plan, result.plan.spec
    rows = result.test_rows
    options = next(iter(plan.problems.values())).options
    objective = options.objectives[0]
    term = objective.all_terms[0]
    primary = term.column  # the ranking's metric: the first objective's, over its window
    limits = spec.deployment_limits
    failure = options.failure
    tables = rankings(rows, primary, spec.seed)
    sentences = verdict(rows, primary, spec.seed, limits, failure)
    edges = edge_sentences(plan.problems, result.best)
    figures = out / "figures"
    for folder in (figures, out / "best", out / "trials"):
        folder.mkdir(parents=True, exist_ok=True)
    feasible: dict[str, dict[int, dict]] = {}
    for name, problem in plan.problems.items():
        feasible[name] = {}
        for j, seed in enumerate(plan.seeds):
            study = result.studies[name, seed]
            scenario = problem.candidate_scenario(result.best[name][seed], name=f"{spec.name}-{name}-seed-{seed}")
            text = (
                f"# fuzzyftc study {spec.name}: {name} as tuned on the training set, sampler seed {seed}, "
                "under the constraints\n" + dump_scenario(scenario)
            ).encode()
            write_atomic(out / "best" / f"{name}-seed-{seed}.toml", text)
            if j == 0:
                write_atomic(out / "best" / f"{name}.toml", text)
            write_atomic(
                out / "trials" / f"{name}-seed-{seed}.csv",
                trials_frame(study).to_csv(index=False, float_format="%.8g").encode(),
            )
            feasible[name][seed] = {"feasible": len(feasible_trials(study)), "completed": len(completed_trials(study))}
    write_atomic(out / "test_runs.csv", rows.to_csv(index=False, float_format="%.8g").encode())
    if result.front_rows is not None:
        write_atomic(out / "front_runs.csv", result.front_rows.to_csv(index=False, float_format="%.8g").encode())
    x_label, y_label = pareto_axes(plan)
    trials = {}
    for name in plan.problems:
        values = [_trial_values(result.studies[name, s], x_label, y_label, failure) for s in plan.seeds]
        trials[name] = (np.concatenate([v[0] for v in values]), np.concatenate([v[1] for v in values]))
    plot_pareto(trials, x_label, y_label, figures / "pareto.png")
    constrained = rows[rows["choice"] == "constrained"]
    plot_sets(constrained, primary, metric_label(primary), spec.seed, figures / "sets.png")
    chattering = next((c for c in limits if "chattering_applied" in c.all_terms[0].column), None)
    plot_front(
        rows,
        result.front_rows,
        primary,
        "chattering_applied",
        None if chattering is None else chattering.max,
        figures / "front.png",
    )
    plot_seed_spread(rows, primary, metric_label(primary), spec.seed, figures / "seeds.png")
    first = plan.seeds[0]
    plot_magnitudes(constrained[constrained["tuning_seed"] == first], figures / "magnitude.png")
    run, trajectories = representative(result)
    plot_trajectories(
        trajectories,
        f"test set {run.set}, seed {run.seed}: every controller as tuned (sampler seed {first}, constrained)",
        figures / "trajectories.png",
    )
    test_runs = {name: int((rows["controller"] == name).sum()) for name in plan.problems}
    front_runs = (
        {name: int((result.front_rows["controller"] == name).sum()) for name in plan.problems}
        if result.front_rows is not None
        else {}
    )
    paired = []
    for entry in tables:
        if entry["choice"] != "constrained":
            continue
        chosen = constrained[constrained["tuning_seed"] == entry["tuning_seed"]]
        leader = entry["table"].iloc[0]["controller"]
        for other in entry["table"]["controller"].iloc[1:]:
            overall = paired_comparison(chosen, primary, leader, other, spec.seed)
            paired.append(
                {"tuning_seed": entry["tuning_seed"], "leader": leader, "other": other, "set": "all", **overall}
            )
            for test_set in dict.fromkeys(chosen["set"]):
                one = chosen[chosen["set"] == test_set]
                paired.append(
                    {
                        "tuning_seed": entry["tuning_seed"],
                        "leader": leader,
                        "other": other,
                        "set": test_set,
                        **paired_comparison(one, primary, leader, other, spec.seed),
                    }
                )
    spread = {
        name: {
            int(s): float(np.nanmean(group["value"]))
            for s, group in constrained[constrained["controller"] == name]
            .assign(value=lambda f: per_run(f, primary))
            .groupby("tuning_seed")
        }
        for name in plan.problems
    }
    summary = {
        "study": spec.name,
        "description": spec.description,
        "seed": spec.seed,
        "tuning_seeds": plan.seeds,
        "sampler": spec.sampler,
        "budget": spec.budget,
        "trials": plan.trials,
        "train_runs": plan.train_runs,
        "test_runs": len(plan.test_runs),
        "primary": primary,
        "window": term.window or "whole",
        "settling_time": spec.settling_time,
        "objective": objective.label,
        "constraints": [_limit(c) for c in options.constraints],
        "limits": [_limit(c) for c in limits],
        "held_out": [
            {"set": s, "family": r.family, "group": r.group, "reasons": list(r.reasons)}
            for s, r in {r.set: r for r in plan.test_runs}.items()
        ],
        "simulated_runs": {
            n: {"tuning": result.tuning_runs[n], "test": test_runs[n], "front": front_runs.get(n, 0)}
            for n in plan.problems
        },
        "best": {n: {str(s): p for s, p in v.items()} for n, v in result.best.items()},
        "unconstrained": {n: {str(s): p for s, p in v.items()} for n, v in result.unconstrained.items()},
        "feasible_trials": {n: {str(s): v for s, v in seeds.items()} for n, seeds in feasible.items()},
        "rankings": [
            {"tuning_seed": e["tuning_seed"], "choice": e["choice"], "table": e["table"].to_dict("records")}
            for e in tables
        ],
        "ranking": tables[0]["table"].to_dict("records"),
        "group_winners": [
            {
                "group": g["group"],
                "verdict": g["verdict"],
                "per_seed": {str(s): w for s, w in g["per_seed"].items()},
            }
            for g in group_winners(rows, primary, spec.seed)
        ],
        "deployability": deployability(rows, limits, failure).to_dict("records") if limits else [],
        "paired": paired,
        "per_set": per_set(constrained, primary, spec.seed).to_dict("records"),
        "tuning_spread": {n: {str(s): v for s, v in seeds.items()} for n, seeds in spread.items()},
        "verdict": sentences,
        "edges": edges,
        "machine": machine(),
        "seconds": {**result.seconds, "total": wall_seconds},
        "peak_memory_mb": peak_memory_mb(),
    }
    write_atomic(out / "summary.json", (json.dumps(to_json_ready(summary), indent=2) + "\n").encode())
    write_atomic(out / "report.html", render(summary, rows, figures).encode("utf-8"))
    return summary


def _limit(constraint) -> dict:
    return {
        "label": constraint.label,
        "metric": constraint.all_terms[0].column,
        "statistic": constraint.statistic,
        "max": constraint.max,
    }


def ranking_rows(records: list[dict], metrics, limits_by_controller: dict) -> list[tuple]:
    rows = []
    for r in records:
        cells = [int(r["rank"]), r["controller"], f"{int(r['failed'])} / {int(r['runs'])}"]
        cells.append(f"{_fmt(r['score'])} [{_fmt(r['score_low'])}, {_fmt(r['score_high'])}]")
        for metric, _ in metrics:
            cells.append(f"{_fmt(r[metric])} [{_fmt(r[metric + '_low'])}, {_fmt(r[metric + '_high'])}]")
        if limits_by_controller:
            cells.append(limits_by_controller.get(r["controller"], "—"))
        rows.append(tuple(cells))
    return rows


def render(summary: dict, rows, figures: Path) -> str:
    metrics = present_metrics(rows)
    primary = summary["primary"]
    deploy: dict[str, dict[int, bool]] = {}
    for d in summary["deployability"]:
        deploy.setdefault(d["controller"], {})[d["tuning_seed"]] = d["deployable"]
    rankings_html = []
    for entry in summary["rankings"]:
        by = (
            {n: _fmt(v.get(entry["tuning_seed"])) for n, v in deploy.items()}
            if entry["choice"] == "constrained"
            else {}
        )
        headers = ["rank", "controller", "failed / test runs", "score", *[label for _, label in metrics]]
        if by:
            headers.append("deployable")
        title = f"tuning seed {entry['tuning_seed']}, {entry['choice']}"
        rankings_html.append(f"<h3>{escape(title)}</h3>" + _table(headers, ranking_rows(entry["table"], metrics, by)))
    winners_html = _table(
        ["group of test sets", "verdict (all tuning seeds)", *[f"seed {s}" for s in summary["tuning_seeds"]]],
        [
            (
                g["group"],
                g["verdict"] or "no winner",
                *[w["winner"] or f"no winner ({', '.join([w['leader'], *w['tied']])})" for w in g["per_seed"].values()],
            )
            for g in summary["group_winners"]
        ],
    )
    limit_labels = [c["label"] for c in summary["limits"]]
    deploy_html = _table(
        ["controller", "tuning seed", "failed test runs", *limit_labels, "deployable"],
        [
            (d["controller"], d["tuning_seed"], d["failed"], *[d[k] for k in limit_labels], d["deployable"])
            for d in summary["deployability"]
        ],
        numeric=tuple(limit_labels),
    )
    paired_html = _table(
        ["tuning seed", "leader", "other", "test set", "pairs", "ratio other/leader", "95 % interval", "Wilcoxon p"],
        [
            (
                p["tuning_seed"],
                p["leader"],
                p["other"],
                p["set"],
                p["pairs"],
                p["ratio"],
                f"[{_fmt(p['low'])}, {_fmt(p['high'])}]",
                p["wilcoxon_p"],
            )
            for p in summary["paired"]
        ],
        numeric=("pairs", "ratio other/leader", "Wilcoxon p"),
    )
    held_html = _table(
        ["test set", "family", "group", "what differs from training"],
        [
            (h["set"], h["family"], h["group"], "; ".join(h["reasons"]) or "magnitudes, onsets, seeds")
            for h in summary["held_out"]
        ],
    )
    runs_html = _table(
        ["controller", "tuning seed", "feasible / completed trials", "tuned parameters (constrained)"],
        [
            (
                n,
                s,
                f"{summary['feasible_trials'][n][s]['feasible']} / {summary['feasible_trials'][n][s]['completed']}",
                ", ".join(f"{k} = {_fmt(p)}" for k, p in params.items()),
            )
            for n, seeds in summary["best"].items()
            for s, params in seeds.items()
        ],
    )
    limits_html = ", ".join(escape(c["label"]) for c in summary["limits"]) or "none"
    constraints_html = ", ".join(escape(c["label"]) for c in summary["constraints"]) or "none"
    verdict_html = "".join(f"<li>{escape(s)}</li>" for s in summary["verdict"])
    edges_html = "".join(f"<li>{escape(s)}</li>" for s in summary["edges"]) or "<li>none</li>"
    m = summary["machine"]
    machine_html = escape(
        f"{m['cpu']} (LLVM: {m['llvm_cpu']}; vector features {', '.join(m['vector_features'])}); "
        + ", ".join(f"{k} {v}" for k, v in m["versions"].items())
    )
    seconds = _table(
        ["phase", "wall time [s]"], [(k, float(v)) for k, v in summary["seconds"].items()], numeric=("wall time [s]",)
    )
    memory = summary["peak_memory_mb"]
    return f"""<!DOCTYPE html>
<html lang="en"><head><meta charset="utf-8"><title>fuzzyftc study {escape(summary["study"])}</title>
<style>{STYLE}</style></head><body>
<h1>Study {escape(summary["study"])}</h1>
<p>{escape(summary["description"])}</p>
<p>Each controller was tuned on the same {summary["train_runs"]} training runs for {summary["trials"]} trials
(sampler {escape(summary["sampler"])}) once per tuning seed ({", ".join(map(str, summary["tuning_seeds"]))}),
minimising {escape(summary["objective"])} under the constraints {constraints_html}, then evaluated with its chosen
parameters on {summary["test_runs"]} held-out test runs. The ranking metric is <b>{escape(metric_label(primary))}</b>
(<code>{escape(primary)}</code>, window <code>{escape(summary["window"])}</code>: from the first fault's onset;
the transient window is 0 to {_fmt(summary["settling_time"])} s). Means are over the completed test runs; brackets are
95 % bootstrap intervals that resample the runs within each test set; comparisons are paired by test set and run
seed. The ranking is by failed runs, then by <b>score</b>: the geometric mean over the test sets of the
controller's mean on the set divided by the lowest mean on that set (1 = the lowest on every set), so that every
test set weighs equally, whatever the size of its errors; the means of the other columns are over all completed
runs, and a set where errors are radians (a stuck actuator) dominates them. A statement of the verdict holds for
the study only if it holds with every tuning seed. Deployable means
meeting, on the test runs, {limits_html}.</p>
<h2 id="verdict">Verdict</h2>
<ul>{verdict_html}</ul>
<h2 id="winners">Winners per group of test sets (constrained, {escape(primary)})</h2>
{winners_html}
<h2 id="sets">{escape(metric_label(primary))} per test set</h2>
{_img(figures / "sets.png", "post-fault error per test set")}
<h2 id="ranking">Rankings on the test set, per tuning seed</h2>
{"".join(rankings_html)}
<h2 id="seeds">The spread of tuning itself</h2>
{_img(figures / "seeds.png", "test metric per tuning seed")}
<h2 id="deployable">Deployability under the limits (on the test runs)</h2>
{deploy_html}
<h2 id="front">Post-fault error against applied chattering on the test set</h2>
{_img(figures / "front.png", "feasible Pareto front on the test set")}
<h2 id="held-out">The test sets against the training set</h2>
{held_html}
<h2 id="runs">Tuned parameters and feasible trials</h2>
{runs_html}
<ul>{edges_html}</ul>
<h2 id="paired">Paired comparisons with the leader</h2>
{paired_html}
<h2 id="pareto">Pareto fronts of the tuning trials (training set)</h2>
{_img(figures / "pareto.png", "Pareto fronts")}
<h2 id="magnitude">Metrics against fault magnitude (first tuning seed; crosses at the top: failed runs)</h2>
{_img(figures / "magnitude.png", "metrics against fault magnitude")}
<h2 id="trajectories">Representative trajectories</h2>
{_img(figures / "trajectories.png", "trajectories")}
<h2 id="machine">Machine, wall time and memory</h2>
<p class="small">{machine_html}. Peak resident memory: {memory["main"]:.0f} MB (main process),
{memory["largest_worker"]:.0f} MB (largest worker). Bits of a run may differ on another CPU (other vector units,
another libm); the spread over tuning seeds above is the measure of how much a tuned result moves.</p>
{seconds}
</body></html>
"""

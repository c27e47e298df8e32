"""What a study writes into its folder, and its ``report.html``.

``study.db`` (the Optuna studies, one per controller), ``best/<controller>.toml`` (the tuned
controller on the base scenario: ``fuzzyftc run`` runs it), ``trials/<controller>.csv``,
``test_runs.csv`` (one row per controller and test run), ``summary.json`` (ranking, verdict, runs
per controller, wall times) and ``report.html`` with its figures embedded (also in ``figures/``).
"""

from __future__ import annotations

import json
from html import escape
from pathlib import Path

import numpy as np

from ..campaigns.storage import write_atomic
from ..metrics import to_json_ready
from ..report.html import STYLE, _fmt, _img, _table
from ..scenarios import dump_scenario
from .figures import plot_magnitudes, plot_pareto, plot_trajectories
from .run import StudyResult
from .stats import edge_sentences, per_set, present_metrics, ranking, saturation_sentences, verdict


def _trial_axes(result: StudyResult) -> tuple[str, str]:
    """The Pareto figure's axes: the first two objectives, or the first objective and monitor."""
    options = next(iter(result.plan.problems.values())).options
    labels = [o.label for o in [*options.objectives, *options.monitors]]
    return labels[0], (labels[1] if len(labels) > 1 else labels[0])


def _trial_values(study, x: str, y: str, failure: float):
    """The completed trials' ``x`` and ``y``; a trial with a failed run (valued ``failure``) as NaN."""
    from ..tuning.files import trials_frame

    frame = trials_frame(study)
    frame = frame[frame["state"] == "COMPLETE"]
    xs, ys = frame[x].to_numpy(float), frame[y].to_numpy(float)
    failed = (xs >= failure) | (ys >= failure)
    return np.where(failed, np.nan, xs), np.where(failed, np.nan, ys)


def representative(result: StudyResult):
    """Full trajectories of every tuned controller on the first seed of the report's test set."""
    from ..scenarios.loader import validate_scenario
    from ..simulation import simulate_batch

    plan = result.plan
    names = list(dict.fromkeys(run.set for run in plan.test_runs))
    chosen = plan.spec.trajectory or names[len(names) // 2]
    index = next(j for j, run in enumerate(plan.test_runs) if run.set == chosen)
    scenarios = [
        validate_scenario(plan.test_raws(name, result.best[name])[index], f"{name} on {chosen}")
        for name in plan.problems
    ]
    return plan.test_runs[index], dict(zip(plan.problems, simulate_batch(scenarios, keep="full")))


def write_study(result: StudyResult, out: Path, wall_seconds: float) -> dict:
    """Write the study's files into ``out`` and return its summary."""
    plan, spec = result.plan, result.plan.spec
    rows = result.test_rows
    primary = next(iter(plan.problems.values())).options.objectives[0]
    primary_metric = primary.metric if primary.metric and "." not in primary.metric else "rmse"
    table = ranking(rows, primary_metric, spec.seed)
    sentences = verdict(rows, table, primary_metric, spec.seed)
    sentences += saturation_sentences(table, float(plan.base.get("sim", {}).get("T", 20.0)))
    sentences += edge_sentences(plan.problems, result.best)
    figures = out / "figures"
    figures.mkdir(parents=True, exist_ok=True)
    (out / "best").mkdir(exist_ok=True)
    (out / "trials").mkdir(exist_ok=True)
    from ..tuning.files import trials_frame

    for name, problem in plan.problems.items():
        scenario = problem.candidate_scenario(result.best[name], name=f"{spec.name}-{name}-tuned")
        write_atomic(
            out / "best" / f"{name}.toml",
            (f"# fuzzyftc study {spec.name}: {name} as tuned on the training set\n" + dump_scenario(scenario)).encode(),
        )
        write_atomic(
            out / "trials" / f"{name}.csv",
            trials_frame(result.studies[name]).to_csv(index=False, float_format="%.8g").encode(),
        )
    write_atomic(out / "test_runs.csv", rows.to_csv(index=False, float_format="%.8g").encode())
    x_label, y_label = _trial_axes(result)
    failure = next(iter(plan.problems.values())).options.failure
    plot_pareto(
        {n: _trial_values(s, x_label, y_label, failure) for n, s in result.studies.items()},
        x_label,
        y_label,
        figures / "pareto.png",
    )
    plot_magnitudes(rows, figures / "magnitude.png")
    run, trajectories = representative(result)
    plot_trajectories(
        trajectories, f"test set {run.set}, seed {run.seed}: every controller as tuned", figures / "trajectories.png"
    )
    test_runs = {name: int((rows["controller"] == name).sum()) for name in plan.problems}
    summary = {
        "study": spec.name,
        "description": spec.description,
        "seed": spec.seed,
        "sampler": spec.sampler,
        "budget": spec.budget,
        "trials": plan.trials,
        "train_runs": plan.train_runs,
        "test_runs": len(plan.test_runs),
        "primary": primary_metric,
        "simulated_runs": {n: {"tuning": result.tuning_runs[n], "test": test_runs[n]} for n in plan.problems},
        "best": result.best,
        "ranking": table.to_dict("records"),
        "verdict": sentences,
        "seconds": {**result.seconds, "total": wall_seconds},
    }
    write_atomic(out / "summary.json", (json.dumps(to_json_ready(summary), indent=2) + "\n").encode())
    html = render(summary, table, rows, figures)
    write_atomic(out / "report.html", html.encode("utf-8"))
    return summary


def ranking_rows(table, metrics) -> list[tuple]:
    rows = []
    for _, r in table.iterrows():
        cells = [int(r["rank"]), r["controller"], f"{int(r['failed'])} / {int(r['runs'])}"]
        for metric, _ in metrics:
            cells.append(f"{_fmt(r[metric])} [{_fmt(r[metric + '_low'])}, {_fmt(r[metric + '_high'])}]")
        rows.append(tuple(cells))
    return rows


def render(summary: dict, table, rows, figures: Path) -> str:
    metrics = present_metrics(rows)
    ranking_html = _table(
        ["rank", "controller", "failed / test runs", *[label for _, label in metrics]], ranking_rows(table, metrics)
    )
    runs_html = _table(
        ["controller", "tuning runs", "test runs", "tuned parameters"],
        [
            (n, v["tuning"], v["test"], ", ".join(f"{k} = {_fmt(p)}" for k, p in summary["best"][n].items()))
            for n, v in summary["simulated_runs"].items()
        ],
        numeric=("tuning runs", "test runs"),
    )
    sets = per_set(rows, summary["primary"])
    sets_html = _table(
        ["controller", "test set", "family", "magnitude", f"mean {summary['primary']}", "failed"],
        [
            (
                r["controller"],
                r["set"],
                r["family"],
                r["magnitude"],
                r["mean"],
                f"{int(r['failed'])} / {int(r['runs'])}",
            )
            for _, r in sets.iterrows()
        ],
        numeric=("magnitude", f"mean {summary['primary']}"),
    )
    seconds = _table(
        ["phase", "wall time [s]"], [(k, float(v)) for k, v in summary["seconds"].items()], numeric=("wall time [s]",)
    )
    verdict_html = "".join(f"<li>{escape(s)}</li>" for s in summary["verdict"])
    return f"""<!DOCTYPE html>
<html lang="en"><head><meta charset="utf-8"><title>fuzzyftc study {escape(summary["study"])}</title>
<style>{STYLE}</style></head><body>
<h1>Study {escape(summary["study"])}</h1>
<p>{escape(summary["description"])}</p>
<p>Each controller was tuned on the same {summary["train_runs"]} training runs for {summary["trials"]} trials
(sampler {escape(summary["sampler"])}, seed {summary["seed"]}, budget {summary["budget"]} simulated runs), then
evaluated once with its chosen parameters on {summary["test_runs"]} held-out test runs that share no scenario with
the training runs. Means are over the completed test runs; brackets are 95 % percentile bootstrap intervals;
ranked by failed runs, then by mean {escape(summary["primary"])}.</p>
<h2 id="verdict">Verdict</h2>
<ul>{verdict_html}</ul>
<h2 id="ranking">Ranking on the test set</h2>
{ranking_html}
<h2 id="runs">Simulated runs and tuned parameters</h2>
{runs_html}
<h2 id="pareto">Pareto fronts of the tuning trials</h2>
{_img(figures / "pareto.png", "Pareto fronts")}
<h2 id="magnitude">Metrics against fault magnitude (crosses at the top: failed runs)</h2>
{_img(figures / "magnitude.png", "metrics against fault magnitude")}
<h2 id="trajectories">Representative trajectories</h2>
{_img(figures / "trajectories.png", "trajectories")}
<h2 id="sets">Per test set</h2>
{sets_html}
<h2 id="time">Wall time</h2>
{seconds}
</body></html>
"""

"""``fuzzyftc study FILE --out DIR``: tune every controller fairly, test on held-out faults, report.

A file with a ``[study]`` table is a comparative study (:mod:`.run`); one with a ``[claims]``
table is the paper's-claims study (:mod:`.claims`). Exit codes as ``fuzzyftc tune``: 2 bad input,
1 a batch that failed on the cluster, 130 interrupted (``--resume`` continues the tuning).
"""

from __future__ import annotations

import time
from pathlib import Path
from typing import TYPE_CHECKING, Annotated

import typer
from rich.markup import escape

from ..campaigns.cluster import DEFAULT_DASHBOARD
from ..command_line import (
    EXIT_FAILED,
    EXIT_INTERRUPTED,
    DashboardOption,
    SchedulerOption,
    console,
    fail,
    import_modules_or_fail,
)
from ..tuning.command import prepare_folder, trial_progress

if TYPE_CHECKING:  # pragma: no cover
    from .claims import ClaimsPlan
    from .run import StudyPlan


def study(
    file: Annotated[Path, typer.Argument(help="The study file (TOML with a [study] or [claims] table)")],
    out: Annotated[Path, typer.Option("--out", "-o", help="Folder for report.html, summary.json, study.db")] = Path(
        "out/study"
    ),
    quick: Annotated[
        bool, typer.Option("--quick", help="The file's quick settings: a small budget, fewer seeds")
    ] = False,
    resume: Annotated[bool, typer.Option("--resume", help="Continue the tuning stored in DIR/study.db")] = False,
    storage: Annotated[str | None, typer.Option(help="An Optuna database URL; default: sqlite DIR/study.db")] = None,
    scheduler: SchedulerOption = None,
    dashboard: DashboardOption = DEFAULT_DASHBOARD,
    workers: Annotated[
        int | None, typer.Option(min=1, help="Local cluster: worker processes (default: one per core)")
    ] = None,
    module: Annotated[
        list[str] | None,
        typer.Option("--module", "--plant-module", help="A module or .py file that registers plants or controllers"),
    ] = None,
):
    """Tune each controller of a study file on its training set, evaluate on its test set, write DIR/report.html."""
    from ..campaigns import RunEvaluator
    from ..scenarios import ScenarioError
    from ..tuning.spec import read_toml_file
    from ..tuning.tuner import storage_url

    started = time.perf_counter()
    modules = import_modules_or_fail(module)
    plan: ClaimsPlan | StudyPlan
    try:
        raw = read_toml_file(file, "study")
        if "claims" in raw:
            from .claims import plan_claims, read_claims_file

            plan = plan_claims(read_claims_file(file, quick), file.parent, str(file))
        else:
            from .run import plan_study
            from .spec import read_study_file

            spec = read_study_file(file)
            plan = plan_study(spec.quickened() if quick else spec, file.parent, str(file), modules)
        prepare_folder(out, "study")
    except ScenarioError as exc:
        fail(str(exc))
    database = out / "study.db"
    if storage is None and not resume and database.exists():
        # never deleted: a rerun would leave the old report beside a database half of a new study
        fail(
            f"--out {out} holds a study's tuning ({database.name}): continue it with --resume, "
            "or give another --out (or delete the folder) for a new study"
        )
    url = storage_url(storage or str(database))
    bar = trial_progress(console)
    task = bar.add_task("", total=plan.trials, best="-", rate="")

    def on_controller(name):
        bar.reset(task, total=plan.trials, description=name, best="-", rate="")

    def on_batch(report):
        best = "-" if report.best is None else ", ".join(f"{v:.5g}" for v in report.best)
        rate = f"{report.runs / max(report.batch_seconds, 1e-9) if report.runs else 0:,.0f} runs/s"
        bar.update(task, completed=report.completed, best=best, rate=rate)

    console.print(plan.describe(), highlight=False)
    try:
        with (
            RunEvaluator(
                scheduler=scheduler, workers=workers, chunk=plan.chunk, modules=modules, dashboard=dashboard
            ) as evaluator,
            bar,
        ):
            if evaluator.dashboard:
                console.print(f"Dask dashboard: {evaluator.dashboard}", highlight=False)
            result = plan.execute(url, evaluator, resume=resume, on_controller=on_controller, on_batch=on_batch)
        summary = plan.write(result, out, time.perf_counter() - started)
    except ScenarioError as exc:
        fail(str(exc))
    except KeyboardInterrupt:
        fail(
            f"interrupted; the trials told so far are in the storage: continue with fuzzyftc study {file} "
            f"--out {out} --resume",
            EXIT_INTERRUPTED,
        )
    except Exception as exc:  # the cluster: a task that failed
        fail(f"a batch failed: {type(exc).__name__}: {exc}; continue with --resume", EXIT_FAILED)
    for line in plan.closing(summary):
        console.print(escape(line), highlight=False)
    console.print(f"report: {out / 'report.html'}  ({summary['seconds']['total']:.0f} s)", highlight=False)

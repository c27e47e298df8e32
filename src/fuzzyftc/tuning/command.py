"""``fuzzyftc tune FILE --out DIR``: tune a controller's parameters on Dask, stored in Optuna.

Exit codes: 2 bad input (the tuning file, a study of another problem in the storage, an unusable
``--out``), 1 a batch that failed on the cluster, 130 interrupted (the trials told so far are in
the storage; ``--resume`` continues).
"""

from __future__ import annotations

from pathlib import Path
from typing import Annotated

import typer
from rich.console import Console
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


def trial_progress(console: Console):
    """A Rich progress bar of trials with the best value so far and the runs per second."""
    from rich.progress import (
        BarColumn,
        MofNCompleteColumn,
        Progress,
        TextColumn,
        TimeElapsedColumn,
        TimeRemainingColumn,
    )

    return Progress(
        TextColumn("{task.description}"),
        BarColumn(),
        MofNCompleteColumn(),
        TextColumn("trials"),
        TextColumn("best {task.fields[best]}"),
        TextColumn("{task.fields[rate]}"),
        TimeElapsedColumn(),
        TextColumn("ETA"),
        TimeRemainingColumn(),
        console=console,
    )


def prepare_folder(out: Path, command: str = "tune") -> None:
    """Create ``out`` for ``command`` (``tune`` or ``study``), marked as its folder, or check that it
    is one (:func:`fuzzyftc.outputs.prepare_in_place_folder`: never a link, a file, foreign files or
    another command's folder)."""
    from ..outputs import prepare_in_place_folder

    prepare_in_place_folder(out, command)


def tune(
    file: Annotated[Path, typer.Argument(help="The tuning file (TOML with a [tune] table)")],
    out: Annotated[Path, typer.Option("--out", "-o", help="Folder for tuning.db, best.toml, trials.csv")] = Path(
        "out/tune"
    ),
    storage: Annotated[
        str | None,
        typer.Option(help="An Optuna database URL (e.g. postgresql://host/db); default: sqlite DIR/tuning.db"),
    ] = None,
    resume: Annotated[
        bool, typer.Option("--resume", help="Continue the study stored for this file: the trial count goes on")
    ] = False,
    trials: Annotated[
        int | None, typer.Option(min=1, help="Completed trials to reach (default: the file's tune.trials)")
    ] = None,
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
    """Tune the parameters a tuning file names; write DIR/best.toml (runs with `fuzzyftc run`)."""
    from ..campaigns import RunEvaluator
    from ..scenarios import ScenarioError
    from .files import load_problem, write_outputs
    from .tuner import run_tuning, storage_url, trial_runs

    modules = import_modules_or_fail(module)
    try:
        problem, spec = load_problem(file, modules)
        prepare_folder(out)
    except ScenarioError as exc:
        fail(str(exc))
    target = trials or spec.trials
    url = storage_url(storage or str(out / "tuning.db"))
    console.print(
        f"[bold]{escape(problem.name)}[/]: {len(problem.parameters)} parameters, "
        f"{len(problem.runs)} runs per candidate, sampler {spec.sampler}, batches of {spec.batch}; "
        f"objectives: {escape(', '.join(problem.objective_labels))}",
        highlight=False,
    )
    bar = trial_progress(console)
    task = bar.add_task("tuning", total=target, best="-", rate="")

    def on_start(done, stale):
        if done or stale:
            console.print(
                f"resuming: {done} trials done"
                + (f", {stale} left running by the stop marked failed" if stale else ""),
                highlight=False,
            )
        bar.update(task, completed=done)
        bar.start()

    def on_batch(report):
        best = "-" if report.best is None else ", ".join(f"{v:.5g}" for v in report.best)
        rate = f"{report.runs / max(bar.tasks[0].elapsed or 1e-9, 1e-9):,.0f} runs/s"
        bar.update(task, completed=report.completed, best=best, rate=rate)

    try:
        with RunEvaluator(
            scheduler=scheduler, workers=workers, chunk=spec.chunk, modules=modules, dashboard=dashboard
        ) as evaluator:
            if evaluator.dashboard:
                console.print(f"Dask dashboard: {evaluator.dashboard}", highlight=False)
            study = run_tuning(problem, url, evaluator, target, resume=resume, on_start=on_start, on_batch=on_batch)
        bar.stop()
        best = write_outputs(problem, study, out)
    except ScenarioError as exc:
        bar.stop()
        fail(str(exc))
    except KeyboardInterrupt:
        bar.stop()
        fail(
            f"interrupted; the trials told so far are stored: continue with fuzzyftc tune {file} --out {out} --resume",
            EXIT_INTERRUPTED,
        )
    except Exception as exc:  # the cluster: a task that failed
        bar.stop()
        fail(
            f"a batch failed: {type(exc).__name__}: {exc}; the trials told so far are stored, continue with --resume",
            EXIT_FAILED,
        )
    from .files import trials_frame
    from .tuner import completed_trials, feasible_trials, objective_values, select_trial

    chosen = select_trial(study)
    feasible = (
        f"; {len(feasible_trials(study))} of {len(completed_trials(study))} completed trials meet the constraints"
        if problem.options.constraints
        else ""
    )
    console.print(
        f"{len(trials_frame(study))} trials ({trial_runs(study):,} simulated runs in the completed ones){feasible}; "
        f"chosen trial {chosen.number}: "
        + ", ".join(
            f"{label} = {v:.6g}" for label, v in zip(problem.objective_labels, objective_values(study, chosen))
        ),
        highlight=False,
    )
    for key, value in chosen.params.items():
        console.print(f"  {key} = {value!r}", highlight=False)
    console.print(f"best scenario: {best}  (fuzzyftc run {best})", highlight=False)

"""``fuzzyftc campaign run | report | scenario``: the campaign commands (a Typer sub-app).

Exit codes as for the other commands: 2 for bad input (a campaign file, a folder of another
campaign or in use by another process, a damaged manifest, a run index out of range, a
``--module`` that is not the campaign's, a scheduler that does not answer), 1 for a campaign
that stopped on a failed chunk, 130 interrupted (Ctrl-C; ``--resume`` continues).

Reading a folder never runs code from it: ``campaign scenario`` imports only the modules given
with ``--module`` on its own command line, each checked first against the SHA-256 the campaign
recorded.
"""

from __future__ import annotations

import sys
from pathlib import Path
from typing import Annotated

import typer
from rich.markup import escape

from ..command_line import (
    EXIT_BAD_INPUT,
    EXIT_FAILED,
    EXIT_INTERRUPTED,
    DashboardOption,
    SchedulerOption,
    console,
    errors,
    fail,
    import_modules_or_fail,
)
from .cluster import DEFAULT_DASHBOARD

campaign_app = typer.Typer(no_args_is_help=True, help="Campaigns: many seeded runs on Dask, resumable, reported.")


def _progress_bar():
    from rich.progress import (
        BarColumn,
        MofNCompleteColumn,
        Progress,
        ProgressColumn,
        TextColumn,
        TimeElapsedColumn,
        TimeRemainingColumn,
    )
    from rich.text import Text

    class RunsPerSecond(ProgressColumn):
        def render(self, task):
            speed = task.finished_speed or task.speed
            return Text(f"{speed:,.0f} runs/s" if speed else "- runs/s", style="progress.data.speed")

    return Progress(
        TextColumn("{task.description}"),
        BarColumn(),
        MofNCompleteColumn(),
        RunsPerSecond(),
        TextColumn("failures {task.fields[failures]}"),
        TimeElapsedColumn(),
        TextColumn("ETA"),
        TimeRemainingColumn(),
        console=console,
    )


@campaign_app.command("run")
def run_command(
    file: Annotated[Path, typer.Argument(help="The campaign file (TOML with a [campaign] table)")],
    out: Annotated[Path, typer.Option("--out", "-o", help="The results folder")] = Path("out/campaign"),
    scheduler: SchedulerOption = None,
    dashboard: DashboardOption = DEFAULT_DASHBOARD,
    workers: Annotated[
        int | None,
        typer.Option(
            min=1, help="Local cluster: worker processes (default: one per core); --scheduler: wait for this many"
        ),
    ] = None,
    resume: Annotated[
        bool, typer.Option("--resume", help="Continue a stopped campaign in --out: compute only the missing chunks")
    ] = False,
    report: Annotated[bool, typer.Option(help="Write DIR/report.html at the end")] = True,
    module: Annotated[
        list[str] | None,
        typer.Option(
            "--module",
            "--plant-module",
            help="A module or .py file that registers plants or controllers (imported on every worker)",
        ),
    ] = None,
):
    """Run a campaign; write DIR/manifest.json, DIR/results/part-*.parquet and DIR/report.html."""
    from .plan import load_plan
    from .run import CampaignFailed, run_campaign
    from .spec import CampaignError

    modules = import_modules_or_fail(module)
    try:
        plan = load_plan(file, modules)
    except CampaignError as exc:
        fail(str(exc))
    console.print(
        f"[bold]{escape(plan.spec.name)}[/]: {plan.n_runs:,} runs ({plan.n_points:,} grid points x "
        f"{plan.spec.replications} replications) in {plan.n_chunks:,} chunks of {plan.spec.chunk}; "
        f"campaign {plan.hash[:12]}",
        highlight=False,
    )
    bar = _progress_bar()
    task = None

    def on_start(progress):
        nonlocal task
        if progress.dashboard:
            console.print(f"Dask dashboard: {progress.dashboard} ({progress.workers} worker threads)", highlight=False)
        for name, reason in (progress.rejected or {}).items():
            errors.print(
                f"[yellow]warning:[/] results/{escape(name)} does not verify: {escape(reason)}",
                highlight=False,
                soft_wrap=True,
            )
        if progress.skipped_runs:
            console.print(f"resuming: {progress.skipped_runs:,} runs already done", highlight=False)
        if progress.versions_changed:
            changes = ", ".join(f"{k} {a} -> {b}" for k, (a, b) in progress.versions_changed.items())
            errors.print(
                f"[yellow]warning:[/] the parts done so far were computed with other versions ({escape(changes)}); "
                "results may differ in the last bits",
                highlight=False,
            )
        task = bar.add_task("runs", total=progress.total_runs, completed=progress.skipped_runs, failures=0)
        bar.start()

    def on_chunk(progress, runs):
        bar.update(task, advance=runs, failures=progress.failures)

    try:
        progress = run_campaign(
            plan,
            out,
            scheduler=scheduler,
            workers=workers,
            resume=resume,
            dashboard=dashboard,
            on_start=on_start,
            on_chunk=on_chunk,
        )
    except CampaignError as exc:
        bar.stop()
        fail(str(exc), EXIT_FAILED if isinstance(exc, CampaignFailed) else EXIT_BAD_INPUT)
    except KeyboardInterrupt:
        bar.stop()
        fail(
            f"interrupted; the chunks written are kept: continue with "
            f"fuzzyftc campaign run {file} --out {out} --resume",
            EXIT_INTERRUPTED,
        )
    bar.stop()
    if progress.done_runs:
        console.print(
            f"{progress.done_runs:,} runs in {progress.seconds:.1f} s "
            f"({progress.done_runs / max(progress.seconds, 1e-9):,.0f} runs/s): "
            f"{progress.diverged} diverged, {progress.errors} raised",
            highlight=False,
        )
    else:
        console.print("nothing to run: every chunk is done", highlight=False)
    console.print(f"results: {out}/results/", highlight=False)
    if report:
        report_command(out)


@campaign_app.command("report")
def report_command(
    out: Annotated[Path, typer.Argument(help="A campaign's results folder")],
):
    """Write DIR/report.html: metrics against each axis, heat maps, divergence, the worst runs."""
    from ..scenarios import ScenarioError
    from .report import write_report

    def warn(line: str) -> None:
        errors.print(f"[yellow]warning:[/] {escape(line)}", highlight=False, soft_wrap=True)

    try:
        path = write_report(out, warn=warn)
    except ScenarioError as exc:  # CampaignError, and a folder in use or unwritable
        fail(str(exc))
    console.print(f"report: {path}", highlight=False)


@campaign_app.command("scenario")
def scenario_command(
    out: Annotated[Path, typer.Argument(help="A campaign's results folder")],
    run: Annotated[int, typer.Argument(help="The run index (the results' `run` column)")],
    module: Annotated[
        list[str] | None,
        typer.Option(
            "--module",
            "--plant-module",
            help="The module or .py file the campaign registered its plants or controllers with (checked "
            "against the SHA-256 its manifest recorded, then imported); nothing named by the folder is imported",
        ),
    ] = None,
):
    """Print run I's fully resolved scenario as TOML; `fuzzyftc run` reruns it to the same metrics."""
    from ..scenarios import ScenarioError, dump_scenario
    from .plan import plan_from_manifest
    from .spec import CampaignError
    from .storage import read_manifest

    try:
        plan = plan_from_manifest(read_manifest(out))
        _check_modules(out, plan.module_records, module or [])
    except (CampaignError, ScenarioError) as exc:
        fail(str(exc))
    import_modules_or_fail(module)
    try:
        scenario = plan.scenario(plan.run_point(run))
    except (CampaignError, ScenarioError) as exc:
        fail(str(exc))
    sys.stdout.write(dump_scenario(scenario))


def _check_modules(out: Path, records: list[dict], given: list[str]) -> None:
    """Refuse, before importing anything, ``--module`` files that are not the code the campaign
    recorded (by SHA-256), and a campaign's module that is not given: a folder names code, it
    never runs it."""
    from ..modules import module_record
    from .spec import CampaignError

    recorded = {r["sha256"]: r["module"] for r in records}
    matched = set()
    for spec in given:
        try:
            record = module_record(str(Path(spec).resolve()) if spec.endswith(".py") else spec)
        except OSError as exc:
            raise CampaignError(f"--module {spec}: cannot be read ({exc.strerror or exc})") from None
        if records and record["sha256"] not in recorded:
            names = ", ".join(f"{r['module']} (sha256 {str(r['sha256'])[:12]})" for r in records)
            raise CampaignError(
                f"--module {spec}: its SHA-256 {str(record['sha256'])[:12]} is not that of a module the campaign "
                f"in {out} ran with ({names}): the file changed, or is another; refusing to import it"
            )
        matched.add(record["sha256"])
    missing = [r for r in records if r["sha256"] not in matched]
    if missing:
        names = ", ".join(f"{r['module']} (sha256 {str(r['sha256'])[:12]})" for r in missing)
        raise CampaignError(
            f"{out}: the campaign registered its plants or controllers with {names}; fuzzyftc does not import "
            "code a results folder names: give that file with --module (it is checked against the SHA-256 first)"
        )

"""The ``fuzzyftc`` command line (Typer + Rich).

Exit codes: 0 success; 2 bad input (one line naming the key, the value and what is allowed; also
for a run too large to allocate and an unusable ``--out``); 3 a run that diverged (its outputs
are written up to the divergence); 4 the plant's function failed during the run (its outputs are
written up to then, marked invalid); 130 interrupted (Ctrl-C: the output folder keeps its
previous contents).
"""

from __future__ import annotations

import sys
from pathlib import Path
from typing import Annotated, Literal, get_args, get_origin

import typer
from rich.markup import escape

from .campaigns.cli import campaign_app
from .command_line import (
    EXIT_BAD_INPUT,
    EXIT_DIVERGED,
    EXIT_INTERRUPTED,
    EXIT_PLANT_ERROR,
    ModuleOption,
    console,
    errors,
    fail,
    import_modules_or_fail,
)
from .scenarios import ScenarioError, dump_scenario, load_scenario, preset_names

app = typer.Typer(
    add_completion=False,
    no_args_is_help=True,
    pretty_exceptions_enable=False,
    help="Direct adaptive fuzzy fault-tolerant tracking control: simulate, reproduce, study.",
)
app.add_typer(campaign_app, name="campaign")  # fuzzyftc campaign run | report | scenario


def _version(value: bool):
    if value:
        from . import __version__

        console.print(f"fuzzyftc {__version__}", highlight=False)
        raise typer.Exit()


@app.callback()
def _options(
    version: Annotated[
        bool, typer.Option("--version", callback=_version, is_eager=True, help="Print the version and exit")
    ] = False,
):
    """Direct adaptive fuzzy fault-tolerant tracking control: simulate, reproduce, study."""


SetOption = Annotated[
    list[str] | None,
    typer.Option(
        "--set", "-s", help="Override a scenario key, KEY=VALUE (value read as TOML), e.g. controller.gamma=3"
    ),
]


def _load(scenario: str, overrides):
    try:
        return load_scenario(scenario, overrides)
    except ScenarioError as exc:
        fail(str(exc))


@app.command()
def run(
    scenario: Annotated[str, typer.Argument(help="A preset name (see `fuzzyftc presets`) or a scenario TOML file")],
    out: Annotated[Path, typer.Option("--out", "-o", help="Folder to write the results into")] = Path("out/run"),
    set_: SetOption = None,
    module: ModuleOption = None,
    no_trajectory: Annotated[
        bool,
        typer.Option(
            "--no-trajectory", help="Keep the metrics only: no trajectory files or figure, memory independent of T"
        ),
    ] = False,
):
    """Simulate one scenario; write trajectory.csv/.parquet, metrics.json, figure.png, scenario.toml."""
    from .outputs import atomic_folder, check_output_folder, write_run
    from .simulation import simulate, simulate_batch

    import_modules_or_fail(module)
    sc = _load(scenario, set_)
    try:
        check_output_folder(out)
        with console.status(escape(f"simulating {sc.name} (the first run of a session compiles the kernel)")):
            result = simulate_batch([sc], keep="metrics", workers=1)[0] if no_trajectory else simulate(sc)
            with atomic_folder(out) as staging:
                write_run(result, staging, trajectory=not no_trajectory)
    except ScenarioError as exc:
        fail(str(exc))
    except KeyboardInterrupt:
        fail(f"interrupted: {out} keeps its previous contents (if any)", EXIT_INTERRUPTED)
    _summary(result, out)
    if result.outcome == "plant_error":
        fail(f"{sc.name}: {result.failure}; outputs written up to then in {out}, marked invalid", EXIT_PLANT_ERROR)
    if result.diverged:
        fail(
            f"{sc.name}: the run diverged at t = {result.diverged_at:g} s "
            f"(a non-finite value or a state beyond sim.divergence_bound = {sc.sim.divergence_bound:g}); "
            f"outputs written up to then in {out}",
            EXIT_DIVERGED,
        )


def _summary(result, out):
    from rich.table import Table

    m = result.metrics()
    table = Table(title=escape(f"{result.scenario.name}: metrics"), title_justify="left")
    table.add_column("output")
    for col in ("rmse", "rmse last 1/4", "peak after fault", "recovery [s]"):
        table.add_column(col, justify="right")

    def fmt(value, spec=".4f"):
        if value is None:
            return "—"
        return "never" if value == float("inf") else format(value, spec)

    for name, v in m["outputs"].items():
        table.add_row(
            name,
            fmt(v["rmse"]),
            fmt(v["rmse_last_quarter"]),
            fmt(v.get("peak_after_fault")),
            fmt(v.get("recovery_time"), ".2f"),
        )
    console.print(table)
    limited = result.scenario.actuator.limit is not None
    for name, v in m["inputs"].items():
        finals = "".join(f", {key[:-6]}(T) {fmt(value, '.3f')}" for key, value in v.items() if key.endswith("_final"))
        saturated = f", saturated {fmt(v['saturated_time'], '.2f')} s" if limited else ""
        console.print(
            f"  {name}: peak {fmt(v['u_peak'], '.3f')}, rms {fmt(v['u_rms'], '.3f')}, chattering "
            f"{fmt(v['chattering'], '.1f')}/s, energy {fmt(v['energy'], '.4g')}{saturated}{finals}",
            highlight=False,
        )
    console.print(f"written to {out}/", highlight=False, markup=False)


@app.command()
def reproduce(
    out: Annotated[Path, typer.Option("--out", "-o", help="Folder for the three cases and report.html")] = Path("out"),
    sweep: Annotated[bool, typer.Option(help="Rerun the K, Q sensitivity study (A2) for the report")] = True,
):
    """Run the paper's three cases and the ambiguity alternatives; write DIR/paper-caseN/ and DIR/report.html."""
    from .outputs import check_output_folder
    from .report import reproduce as reproduce_all

    try:
        check_output_folder(out)
        path = reproduce_all(out, console=console, sweep=sweep)
    except ScenarioError as exc:
        fail(str(exc))
    except KeyboardInterrupt:
        fail(f"interrupted: {out} keeps its previous contents (if any)", EXIT_INTERRUPTED)
    console.print(f"report: {path}", highlight=False)


@app.command()
def controllers(
    module: ModuleOption = None,
):
    """List the controller kinds with their parameters and defaults."""
    from rich.table import Table

    from .controllers import controller_kinds, get_controller

    import_modules_or_fail(module)
    for kind in controller_kinds():
        controller = get_controller(kind)
        table = Table(title=f"[bold]{kind}[/]: {escape(controller.description)}", title_justify="left", show_edge=False)
        table.add_column("key", style="bold")
        table.add_column("default")
        table.add_column("meaning")
        for name, field in controller.Config.model_fields.items():
            if name == "kind":
                continue
            default = field.get_default(call_default_factory=True)
            choices = get_args(field.annotation) if get_origin(field.annotation) is Literal else ()
            meaning = (field.description or "") + (f" (one of: {', '.join(choices)})" if choices else "")
            table.add_row(name, escape("none" if default is None else repr(default)), escape(meaning))
        console.print(table)
        console.print(
            escape(
                f"  logs: {', '.join(controller.signals) or 'nothing'}; "
                f"uses the [fuzzy] section: {'yes' if controller.uses_fuzzy else 'no'}"
            )
            + "\n",
            highlight=False,
        )


@app.command()
def presets():
    """List the packaged scenarios."""
    for name in preset_names():
        sc = load_scenario(name)
        console.print(f"[bold]{name}[/]  {sc.description}", highlight=False)


@app.command()
def show(
    scenario: Annotated[str, typer.Argument(help="A preset name or a scenario TOML file")],
    set_: SetOption = None,
    module: ModuleOption = None,
):
    """Print the fully resolved scenario as TOML."""
    import_modules_or_fail(module)
    sc = _load(scenario, set_)
    sys.stdout.write(dump_scenario(sc))


from .export.command import export_c  # noqa: E402  (the controller as C: fuzzyftc.export)

app.command("export-c")(export_c)
from .explore.command import register as register_explore  # noqa: E402  (it uses the helpers above)

register_explore(app)
from .tuning.command import tune  # noqa: E402  (fuzzyftc.tuning: Optuna and nevergrad on Dask)

app.command("tune")(tune)
from .study.command import study  # noqa: E402  (fuzzyftc.study: tuned fairly, tested on held-out faults)

app.command("study")(study)


def _quiet_teardown() -> None:
    """After Ctrl-C, say nothing more than the one line already printed: an interrupt that landed
    inside a library's bookkeeping (SQLAlchemy's event registry under Optuna) leaves objects whose
    finalizers fail as the interpreter exits, and Python would print each as "Exception ignored"."""
    sys.unraisablehook = lambda unraisable: None


def main():
    """The console entry point: every command, with a last line of defence so that an input problem
    is one line and exit code 2, Ctrl-C exit code 130, and never a traceback."""
    try:
        code = app(standalone_mode=False)
    except typer.Exit as exc:
        if exc.exit_code == EXIT_INTERRUPTED:
            _quiet_teardown()
        sys.exit(exc.exit_code)
    except (typer.Abort, KeyboardInterrupt):  # Ctrl-C, as Typer reports it
        errors.print("[bold red]interrupted[/]", highlight=False)
        _quiet_teardown()
        sys.exit(EXIT_INTERRUPTED)
    except typer.TyperException as exc:  # usage errors (an unknown option, a missing argument)
        exc.show()
        sys.exit(getattr(exc, "exit_code", EXIT_BAD_INPUT))
    except ScenarioError as exc:
        errors.print(f"[bold red]error:[/] {escape(str(exc))}", highlight=False, soft_wrap=True)
        sys.exit(EXIT_BAD_INPUT)
    sys.exit(code if isinstance(code, int) else 0)


if __name__ == "__main__":  # pragma: no cover
    main()

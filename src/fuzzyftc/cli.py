"""The ``fuzzyftc`` command line (Typer + Rich).

Exit codes: 0 success, 2 bad input (the message names the key, the value and what is allowed),
3 a run that diverged (its outputs are written up to the divergence).
"""

from __future__ import annotations

import importlib
import importlib.util
import sys
from pathlib import Path
from typing import Annotated, Literal, Optional, get_args, get_origin

import typer
from rich.console import Console
from rich.markup import escape

from .campaigns.cli import campaign_app
from .scenarios import ScenarioError, dump_scenario, load_scenario, preset_names

app = typer.Typer(add_completion=False, no_args_is_help=True, pretty_exceptions_enable=False,
                  help="Direct adaptive fuzzy fault-tolerant tracking control: simulate, reproduce, study.")
console = Console()
errors = Console(stderr=True)
app.add_typer(campaign_app, name="campaign")  # fuzzyftc campaign run | report | scenario

EXIT_BAD_INPUT = 2
EXIT_DIVERGED = 3

SetOption = Annotated[Optional[list[str]], typer.Option(
    "--set", "-s", help="Override a scenario key, KEY=VALUE (value read as TOML), e.g. controller.gamma=3")]
ModuleOption = Annotated[Optional[list[str]], typer.Option(
    "--module", "--plant-module",
    help="Import a Python module or .py file that registers plants or controllers (register_plant, "
         "register_controller)")]


def _fail(message: str, code: int = EXIT_BAD_INPUT):
    errors.print(f"[bold red]error:[/] {escape(message)}", highlight=False, soft_wrap=True)
    raise typer.Exit(code)


def _import_modules(modules):
    for spec in modules or []:
        try:
            if spec.endswith(".py"):
                path = Path(spec)
                if not path.is_file():
                    _fail(f"--module {spec}: no such file")
                module_spec = importlib.util.spec_from_file_location(path.stem, path)
                module = importlib.util.module_from_spec(module_spec)
                sys.modules[path.stem] = module
                module_spec.loader.exec_module(module)
            else:
                importlib.import_module(spec)
        except typer.Exit:
            raise
        except Exception as exc:  # a user's module: report what it raised, without a traceback
            _fail(f"--module {spec}: importing it failed: {type(exc).__name__}: {exc}")


def _load(scenario: str, overrides):
    try:
        return load_scenario(scenario, overrides)
    except ScenarioError as exc:
        _fail(str(exc))


@app.command()
def run(
    scenario: Annotated[str, typer.Argument(help="A preset name (see `fuzzyftc presets`) or a scenario TOML file")],
    out: Annotated[Path, typer.Option("--out", "-o", help="Folder to write the results into")] = Path("out/run"),
    set_: SetOption = None,
    module: ModuleOption = None,
):
    """Simulate one scenario; write trajectory.csv/.parquet, metrics.json, figure.png, scenario.toml."""
    from .outputs import write_run
    from .simulation import simulate

    _import_modules(module)
    sc = _load(scenario, set_)
    with console.status(f"simulating {sc.name} (the first run of a session compiles the kernel)"):
        result = simulate(sc)
        write_run(result, out)
    _summary(result, out)
    if result.diverged:
        _fail(f"{sc.name}: the run diverged at t = {result.diverged_at:g} s "
              f"(a non-finite value or a state beyond sim.divergence_bound = {sc.sim.divergence_bound:g}); "
              f"outputs written up to then in {out}", EXIT_DIVERGED)


def _summary(result, out):
    from rich.table import Table

    m = result.metrics()
    table = Table(title=f"{result.scenario.name}: metrics", title_justify="left")
    table.add_column("output")
    for col in ("rmse", "rmse last 1/4", "peak after fault", "recovery [s]"):
        table.add_column(col, justify="right")
    for name, v in m["outputs"].items():
        rec = v.get("recovery_time")
        table.add_row(name, f"{v['rmse']:.4f}", f"{v['rmse_last_quarter']:.4f}",
                      f"{v['peak_after_fault']:.4f}" if "peak_after_fault" in v else "—",
                      ("never" if rec == float("inf") else f"{rec:.2f}") if rec is not None else "—")
    console.print(table)
    limited = result.scenario.actuator.limit is not None
    for name, v in m["inputs"].items():
        finals = "".join(f", {key[:-6]}(T) {value:.3f}" for key, value in v.items() if key.endswith("_final"))
        saturated = f", saturated {v['saturated_time']:.2f} s" if limited else ""
        console.print(f"  {name}: peak {v['u_peak']:.3f}, rms {v['u_rms']:.3f}, chattering {v['chattering']:.1f}/s, "
                      f"energy {v['energy']:.4g}{saturated}{finals}", highlight=False)
    console.print(f"written to {out}/", highlight=False)


@app.command()
def reproduce(
    out: Annotated[Path, typer.Option("--out", "-o", help="Folder for the three cases and report.html")] = Path("out"),
    sweep: Annotated[bool, typer.Option(help="Rerun the K, Q sensitivity study (A2) for the report")] = True,
):
    """Run the paper's three cases and the ambiguity alternatives; write DIR/paper-caseN/ and DIR/report.html."""
    from .report import reproduce as reproduce_all

    path = reproduce_all(out, console=console, sweep=sweep)
    console.print(f"report: {path}", highlight=False)


@app.command()
def controllers(
    module: ModuleOption = None,
):
    """List the controller kinds with their parameters and defaults."""
    from rich.table import Table

    from .controllers import controller_kinds, get_controller

    _import_modules(module)
    for kind in controller_kinds():
        controller = get_controller(kind)
        table = Table(title=f"[bold]{kind}[/]: {escape(controller.description)}", title_justify="left",
                      show_edge=False)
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
        console.print(escape(f"  logs: {', '.join(controller.signals) or 'nothing'}; "
                             f"uses the [fuzzy] section: {'yes' if controller.uses_fuzzy else 'no'}") + "\n",
                      highlight=False)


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
    _import_modules(module)
    sc = _load(scenario, set_)
    sys.stdout.write(dump_scenario(sc))


def main():
    app()


if __name__ == "__main__":  # pragma: no cover
    main()

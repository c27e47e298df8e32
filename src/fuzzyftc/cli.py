"""The ``fuzzyftc`` command line (Typer + Rich).

Exit codes: 0 success, 2 bad input (the message names the key, the value and what is allowed),
3 a run that diverged (its outputs are written up to the divergence).
"""

from __future__ import annotations

import importlib
import importlib.util
import sys
from pathlib import Path
from typing import Annotated, Optional

import typer
from rich.console import Console
from rich.markup import escape

from .scenarios import ScenarioError, dump_scenario, load_scenario, preset_names

app = typer.Typer(add_completion=False, no_args_is_help=True, pretty_exceptions_enable=False,
                  help="Direct adaptive fuzzy fault-tolerant tracking control: simulate, reproduce, study.")
console = Console()
errors = Console(stderr=True)

EXIT_BAD_INPUT = 2
EXIT_DIVERGED = 3

SetOption = Annotated[Optional[list[str]], typer.Option(
    "--set", "-s", help="Override a scenario key, KEY=VALUE (value read as TOML), e.g. controller.gamma=3")]
PlantModuleOption = Annotated[Optional[list[str]], typer.Option(
    "--plant-module", help="Import a Python module or .py file that registers plants (register_plant)")]


def _fail(message: str, code: int = EXIT_BAD_INPUT):
    errors.print(f"[bold red]error:[/] {escape(message)}", highlight=False, soft_wrap=True)
    raise typer.Exit(code)


def _import_plant_modules(modules):
    for spec in modules or []:
        try:
            if spec.endswith(".py"):
                path = Path(spec)
                if not path.is_file():
                    _fail(f"--plant-module {spec}: no such file")
                module_spec = importlib.util.spec_from_file_location(path.stem, path)
                module = importlib.util.module_from_spec(module_spec)
                sys.modules[path.stem] = module
                module_spec.loader.exec_module(module)
            else:
                importlib.import_module(spec)
        except typer.Exit:
            raise
        except Exception as exc:  # a user's module: report what it raised, without a traceback
            _fail(f"--plant-module {spec}: importing it failed: {type(exc).__name__}: {exc}")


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
    plant_module: PlantModuleOption = None,
):
    """Simulate one scenario; write trajectory.csv/.parquet, metrics.json, figure.png, scenario.toml."""
    from .outputs import write_run
    from .simulation import simulate

    _import_plant_modules(plant_module)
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
    for name, v in m["inputs"].items():
        console.print(f"  {name}: peak {v['u_peak']:.3f}, rms {v['u_rms']:.3f}, chattering {v['chattering']:.1f}/s, "
                      f"eps_hat(T) {v['eps_hat_final']:.3f}", highlight=False)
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
def presets():
    """List the packaged scenarios."""
    for name in preset_names():
        sc = load_scenario(name)
        console.print(f"[bold]{name}[/]  {sc.description}", highlight=False)


@app.command()
def show(
    scenario: Annotated[str, typer.Argument(help="A preset name or a scenario TOML file")],
    set_: SetOption = None,
    plant_module: PlantModuleOption = None,
):
    """Print the fully resolved scenario as TOML."""
    _import_plant_modules(plant_module)
    sc = _load(scenario, set_)
    sys.stdout.write(dump_scenario(sc))


def main():
    app()


if __name__ == "__main__":  # pragma: no cover
    main()

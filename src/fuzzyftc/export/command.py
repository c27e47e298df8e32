"""``fuzzyftc export-c``: the command (registered in :mod:`fuzzyftc.cli`)."""

from __future__ import annotations

import subprocess
import tempfile
from pathlib import Path
from typing import Annotated

import typer
from rich.markup import escape

#: exit code when ``--check`` finds the C and the simulation apart (or the C does not compile)
EXIT_CHECK_FAILED = 4
#: closed-loop tolerance of ``--check`` on the state, the command and the applied input
CLOSED_LOOP_TOLERANCE = 1e-9


def export_c(
    scenario: Annotated[str, typer.Argument(help="A preset name (see `fuzzyftc presets`) or a scenario TOML file")],
    out: Annotated[Path, typer.Option("--out", "-o", help="Folder to write the C files into")] = Path("out/c"),
    set_: SetOption = None,
    module: ModuleOption = None,
    prefix: Annotated[str, typer.Option(help="Prefix of the C names (<prefix>_step, <prefix>_state, ...)")] = "fz",
    check: Annotated[
        bool,
        typer.Option(
            "--check",
            help="Compile with -Werror, replay the trajectory, and run the C in closed loop with the "
            "simulated plant against the simulation (needs a C compiler)",
        ),
    ] = False,
    compiler: Annotated[str | None, typer.Option(help="C compiler for --check (default: cc, gcc or clang)")] = None,
):
    """Write the scenario's controller step as dependency-free C99 (header, source, replay test)."""
    from ..cli import _load
    from ..command_line import EXIT_INTERRUPTED, console, fail, import_modules_or_fail
    from ..scenarios import ScenarioError
    from .c_code import ExportError
    from .files import export_c as write_files

    import_modules_or_fail(module)
    sc = _load(scenario, set_)
    try:
        with console.status(escape(f"exporting {sc.name} (the first export of a session compiles the kernel)")):
            files = write_files(sc, out, prefix)
    except (ExportError, ScenarioError) as exc:
        fail(str(exc))
    except KeyboardInterrupt:
        fail(f"interrupted: {out} keeps its previous contents (if any)", EXIT_INTERRUPTED)
    g = files.generated
    ram = g.ram()
    mode = "" if sc.sim.mode == "sampled" else " (the scenario says sim.mode = 'continuous'; the C is its sampled mode)"
    console.print(
        f"{g.kind} controller of {sc.name} as C99{mode}: {files.header.name}, {files.source.name}, "
        f"{files.replay.name}, {files.trajectory.name} ({files.samples} samples) in {out}/",
        highlight=False,
        markup=False,
        soft_wrap=True,
    )
    console.print(
        f"  state {ram['state']} bytes, parameters {ram['params']} bytes; step every dt = {g.dt:g} s"
        + ("; integrates the Butterworth filter (the law reads u_f)" if g.filtered else ""),
        highlight=False,
        markup=False,
        soft_wrap=True,
    )
    console.print(
        f"  build and replay:  cd {out} && {files.compile_command} && {files.run_command}",
        highlight=False,
        markup=False,
        soft_wrap=True,
    )
    if check:
        _check(sc, files, prefix, compiler, fail, console)


def _check(sc, files, prefix, compiler, fail, console):
    from .c_code import COMPILE_FLAGS, ExportError
    from .closed_loop import closed_loop_check, compile_c, one_ulp_sensitivity

    folder = files.folder
    try:
        program = compile_c([files.source, files.replay], folder / f"{prefix}_replay", COMPILE_FLAGS.split(), compiler)
    except ExportError as exc:
        fail(str(exc), EXIT_CHECK_FAILED)
    done = subprocess.run([str(program.resolve()), str(files.trajectory.resolve())], capture_output=True, text=True)
    console.print(
        f"  replay: {done.stdout.strip().splitlines()[-1] if done.stdout.strip() else done.stderr.strip()}",
        highlight=False,
        markup=False,
        soft_wrap=True,
    )
    with tempfile.TemporaryDirectory() as work:
        result = closed_loop_check(sc, Path(work), prefix, compiler)
        worst = result.max_difference
        console.print(
            f"  closed loop with the simulated plant, {result.samples} samples: max |x_C - x| = "
            f"{result.max_state_difference:.3g}, max |u_C - u| = {result.max_command_difference:.3g}, "
            f"max |u^f_C - u^f| = {result.max_applied_difference:.3g} (tolerance "
            f"{CLOSED_LOOP_TOLERANCE:g}): {'PASS' if worst <= CLOSED_LOOP_TOLERANCE else 'FAIL'}",
            highlight=False,
            markup=False,
            soft_wrap=True,
        )
    if done.returncode != 0:
        fail(f"{sc.name}: the C step does not reproduce the recorded commands (see above)", EXIT_CHECK_FAILED)
    if not worst <= CLOSED_LOOP_TOLERANCE:
        spread, since = one_ulp_sensitivity(sc)
        console.print(
            f"  the simulation against itself with x(0) moved by one ulp: max |dx| = {spread:.3g}"
            + (f", beyond {CLOSED_LOOP_TOLERANCE:g} from t = {since:g} s" if since < float("inf") else ""),
            highlight=False,
            markup=False,
            soft_wrap=True,
        )
        why = (
            " the loop amplifies last-bit differences as much by itself (docs/export_c.md)"
            if spread > 1e3 * CLOSED_LOOP_TOLERANCE
            else ""
        )
        fail(
            f"{sc.name}: the closed loop with the C departs from the simulation by {worst:.3g};{why or ' see above'}",
            EXIT_CHECK_FAILED,
        )


# resolved by Typer when the command runs; imported last so that either module can be imported first
from ..cli import SetOption  # noqa: E402
from ..command_line import ModuleOption  # noqa: E402

"""What every ``fuzzyftc`` command shares: its consoles, exit codes, one-line failures, and the
import of the user's modules (``--module``).

Exit codes: 0 success; 1 a campaign, tuning or study whose batch failed on the cluster; 2 bad
input (one line naming the key, the value and what is allowed); 3 a run that diverged; 4 the
plant's function failed during the run; 130 interrupted.
"""

from __future__ import annotations

from pathlib import Path
from typing import Annotated, NoReturn

import typer
from rich.console import Console
from rich.markup import escape

console = Console()
errors = Console(stderr=True)

EXIT_FAILED = 1
EXIT_BAD_INPUT = 2
EXIT_DIVERGED = 3
EXIT_PLANT_ERROR = 4
EXIT_INTERRUPTED = 130

ModuleOption = Annotated[
    list[str] | None,
    typer.Option(
        "--module",
        "--plant-module",
        help="Import a Python module or .py file that registers plants or controllers (register_plant, "
        "register_controller)",
    ),
]


def _scheduler_option(address: str | None) -> str | None:
    """``--scheduler``, checked as it is read (the campaign's, the tuning's and the study's)."""
    from .campaigns.cluster import check_scheduler_address
    from .scenarios import ScenarioError

    try:
        return None if address is None else check_scheduler_address(address)
    except ScenarioError as exc:
        fail(str(exc))


def _dashboard_option(address: str) -> str | None:
    """``--dashboard``, checked as it is read; ``none`` is None (no dashboard)."""
    from .campaigns.cluster import check_dashboard_address
    from .scenarios import ScenarioError

    try:
        return check_dashboard_address(address)
    except ScenarioError as exc:
        fail(str(exc))


SchedulerOption = Annotated[
    str | None,
    typer.Option(
        callback=_scheduler_option,
        help="Address of an existing Dask scheduler, e.g. tcp://10.0.0.5:8786 (it has "
        "distributed.comm.timeouts.connect, 30 s, to answer); default: a local cluster",
    ),
]
DashboardOption = Annotated[
    str,
    typer.Option(
        callback=_dashboard_option,
        help="Local cluster: where its Dask dashboard listens, HOST:PORT (0.0.0.0:8787 for other machines too), "
        "or none; default: this machine only, on a free port",
    ),
]


def fail(message: str, code: int = EXIT_BAD_INPUT) -> NoReturn:
    """Print ``error: message`` on stderr (one line, no traceback) and exit with ``code``."""
    errors.print(f"[bold red]error:[/] {escape(message)}", highlight=False, soft_wrap=True)
    raise typer.Exit(code)


def import_modules_or_fail(modules) -> tuple[str, ...]:
    """Import the user's modules that register plants or controllers; returns them as given, a
    ``.py`` file as its absolute path (what Dask workers import again).

    A ``.py`` file is loaded under a private name derived from its path, so that a file called
    ``json.py`` does not replace the standard module; whatever it raises, ``sys.exit`` included,
    is one line and exit code 2.
    """
    from .modules import import_user_module
    from .scenarios.loader import exception_line

    specs = tuple(str(Path(m).resolve()) if m.endswith(".py") else m for m in modules or [])
    for spec in specs:
        try:
            import_user_module(spec)
        except FileNotFoundError:
            fail(f"--module {spec}: no such file")
        except typer.Exit:
            raise
        except SystemExit as exc:
            fail(f"--module {spec}: it called sys.exit({exc.code!r}) while being imported")
        except KeyboardInterrupt:
            raise
        except BaseException as exc:  # a user's module: report what it raised, without a traceback
            fail(f"--module {spec}: importing it failed: {exception_line(exc)}")
    return specs

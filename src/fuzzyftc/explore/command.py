"""The ``fuzzyftc explore`` command, added to the command line by :func:`register`."""

import errno
from typing import Annotated

import typer


def register(app: typer.Typer) -> None:
    """Add ``explore`` to ``app`` (:mod:`fuzzyftc.cli` calls this once its helpers are defined)."""
    from ..cli import SetOption, _load
    from ..command_line import ModuleOption, console, fail, import_modules_or_fail

    @app.command()
    def explore(
        scenario: Annotated[
            str, typer.Argument(help="A preset name (see `fuzzyftc presets`) or a scenario TOML file")
        ] = "paper-case3",
        port: Annotated[int, typer.Option("--port", "-p", help="Port to serve on (0: a free one)")] = 5006,
        browser: Annotated[bool, typer.Option("--browser/--no-browser", help="Open the page in a browser")] = True,
        compare: Annotated[
            str, typer.Option(help="Controller kind of the second run, B ('none': start without it)")
        ] = "pid",
        set_: SetOption = None,
        module: ModuleOption = None,
    ):
        """Explore a scenario live in the browser: every key a control, the eight panels, two controllers."""
        from ..controllers import controller_kinds
        from ..scenarios.loader import read_scenario

        try:
            from .server import serve, warm_up
        except ImportError as exc:
            fail(f"fuzzyftc explore needs Panel ({exc}): pip install 'fuzzyftc[explore]'", 1)

        import_modules_or_fail(module)
        _load(scenario, set_)  # bad input: its one-line message and exit code 2, before a server starts
        if compare != "none" and compare not in controller_kinds():
            fail(f"--compare {compare!r}: unknown controller kind; allowed: none, {', '.join(controller_kinds())}")
        if not 0 <= port <= 65535:
            fail(f"--port {port}: must be 0 to 65535")
        _, raw = read_scenario(scenario, set_)
        compare_kind = None if compare == "none" else compare
        with console.status("loading the compiled loops (the first run of a controller kind compiles it)"):
            warm_up(raw, compare_kind)
        try:
            serve(
                raw,
                port=port,
                show=browser,
                compare=compare_kind,
                on_ready=lambda url: console.print(
                    f"fuzzyftc explore: serving {url}  (Ctrl-C stops it)", highlight=False, soft_wrap=True
                ),
            )
        except OSError as exc:
            if exc.errno == errno.EADDRINUSE:
                fail(f"--port {port}: the port is in use; pass another, or --port 0 for a free one")
            raise

"""``fuzzyftc explore``: the closed loop live in the browser (Panel on a Bokeh server).

Every key of the scenario schema is a control (:mod:`.controls`), validated as ``fuzzyftc run
--set`` validates it; every valid change reruns the loop with the scenario's controller (A) and a
second controller (B) and redraws the paper's eight panels (:mod:`.figures`) and the metrics.
Each browser tab is its own session with its own scenario (:mod:`.app`); :func:`serve` starts
the server (:mod:`.server`), ``fuzzyftc explore`` calls it (:mod:`.command`).
"""

__all__ = ["Explorer", "make_server", "serve"]


def __getattr__(name):
    # Panel is imported on first use, not by every `fuzzyftc` command that imports the CLI
    if name == "Explorer":
        from .app import Explorer

        return Explorer
    if name in ("make_server", "serve"):
        from . import server

        return getattr(server, name)
    raise AttributeError(f"module {__name__!r} has no attribute {name!r}")

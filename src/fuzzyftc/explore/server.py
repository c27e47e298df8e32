"""Serving the explorer: a Panel (Bokeh server) application, one :class:`Explorer` per browser tab."""

from __future__ import annotations

import copy
from collections.abc import Callable

import panel as pn

from ..scenarios.loader import validate_scenario
from .app import Explorer, run_scenario


def warm_up(raw: dict, compare: str | None) -> None:
    """Run the scenario once with each of its two controllers, so that the first page does not
    wait for the loops to be compiled (or loaded from the disk cache)."""
    scenario = validate_scenario(copy.deepcopy(raw))
    short = {"sim": {**raw.get("sim", {}), "T": scenario.sim.dt * 10}}
    run_scenario(validate_scenario({**copy.deepcopy(raw), **short}))
    if compare:
        run_scenario(validate_scenario({**copy.deepcopy(raw), **short, "controller": {"kind": compare}}))


def make_server(
    raw: dict, port: int = 5006, address: str = "localhost", show: bool = False, compare: str | None = "pid"
):
    """A Bokeh server (not yet started) whose every session is a fresh :class:`Explorer` of ``raw``.

    Parameters
    ----------
    raw : dict
        The scenario mapping (:func:`fuzzyftc.scenarios.loader.read_scenario`); it must validate.
    port : int
        0 picks a free port (``server.port`` then tells which).
    address : str
        The interface to listen on; the default serves this machine only.
    show : bool
        Open the page in the default browser once the server starts.
    compare : str or None
        The controller kind of the second run, B (None: the comparison starts off).
    """

    def session():
        return Explorer(raw, compare=compare).view()

    return pn.serve(
        {"/": session}, port=port, address=address, show=show, start=False, title="fuzzyftc explore", verbose=False
    )


def serve(
    raw: dict,
    port: int = 5006,
    address: str = "localhost",
    show: bool = True,
    compare: str | None = "pid",
    on_ready: Callable[[str], None] = print,
) -> None:
    """Start the explorer's server, call ``on_ready(url)`` and serve until interrupted (call
    :func:`warm_up` first for a first page without a wait)."""
    server = make_server(raw, port, address, show, compare)
    on_ready(f"http://{address}:{server.port}/")
    server.start()
    try:
        server.io_loop.start()
    except KeyboardInterrupt:
        pass
    finally:
        server.stop()

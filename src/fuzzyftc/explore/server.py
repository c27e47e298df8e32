"""Serving the explorer: a Panel (Bokeh server) application, one :class:`Explorer` per browser tab.

The server answers only requests addressed to the host names it serves (its ``Host`` header one
of Bokeh's websocket origins, ``localhost:PORT``): a web page elsewhere cannot reach it through
another name that resolves here (DNS rebinding), and gets a 403 before any session is made.
"""

from __future__ import annotations

import copy
from collections.abc import Callable, Collection

import panel as pn
from bokeh.server.util import check_allowlist
from tornado.routing import Matcher, Rule
from tornado.web import RequestHandler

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


class _OtherHost(Matcher):
    """Matches the requests whose ``Host`` header is none of ``served`` (``name:port`` entries)."""

    def __init__(self, served: Collection[str]):
        self.served = served

    def match(self, request):
        return None if check_allowlist(request.host or "", list(self.served)) else {}


class _HostRefused(RequestHandler):
    """403 for a request addressed to a host the server does not serve, whatever its method."""

    def initialize(self, served: Collection[str]) -> None:
        self.served = served

    def prepare(self) -> None:
        self.set_status(403)
        self.set_header("Content-Type", "text/plain; charset=utf-8")
        self.finish(f"this server answers requests for {', '.join(sorted(self.served))} only\n")


def refuse_other_hosts(server) -> None:
    """Make ``server`` (a Bokeh server) answer 403 to every request whose ``Host`` is not one of
    its websocket origins, before Bokeh's handlers see it (Tornado's host routing, which its
    documentation recommends against DNS rebinding)."""
    application = server._tornado  # the server's tornado.web.Application (Panel reads it too)
    served = application.websocket_origins
    application.default_router.rules.insert(0, Rule(_OtherHost(served), _HostRefused, {"served": served}))


def make_server(
    raw: dict,
    port: int = 5006,
    address: str = "localhost",
    show: bool = False,
    compare: str | None = "pid",
    **options,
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
    **options
        Passed to the Bokeh server, e.g. ``unused_session_lifetime_milliseconds``.
    """

    def session():
        return Explorer(raw, compare=compare).view()

    server = pn.serve(
        {"/": session},
        port=port,
        address=address,
        show=show,
        start=False,
        title="fuzzyftc explore",
        verbose=False,
        **options,
    )
    refuse_other_hosts(server)
    return server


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

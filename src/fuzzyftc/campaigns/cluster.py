"""The Dask cluster of campaigns, tuning and studies: an existing scheduler, or a local cluster.

- ``--scheduler ADDRESS`` must be ``tcp://HOST:PORT`` (or ``tls://``, ``ws://``, ``wss://``);
  anything else is refused before anything starts (:func:`check_scheduler_address`). A scheduler
  that does not answer within Dask's ``distributed.comm.timeouts.connect`` (30 s unless
  configured) is one line, whatever the address does: refuse the connection, accept it and stay
  silent, or speak another protocol (:func:`ask_scheduler`).
- The local cluster's dashboard listens on this machine only, on a free port, unless
  ``dashboard`` says where (``0.0.0.0:8787``) or ``None`` turns it off.
- Its worker processes start with SIGINT ignored: Ctrl-C in a terminal reaches every process of
  the foreground group, and workers that die of it print their tracebacks while the main process
  stops the cluster in order and prints its one line. The scheduler (in this process) does not
  time garbage collections: a Ctrl-C landing in its gc callback was lost.
"""

from __future__ import annotations

import asyncio
import logging
import os
import re
import signal
import threading
from contextlib import contextmanager

from ..scenarios.loader import exception_line
from .spec import CampaignError

#: The schemes a client in another process can reach a scheduler by (inproc is in-process only;
#: ucx needs its own libraries and settings).
SCHEDULER_SCHEMES = ("tcp", "tls", "ws", "wss")
#: The local cluster's dashboard unless told otherwise: this machine only, a port that is free
DEFAULT_DASHBOARD = "127.0.0.1:0"

_EXPECTED = "expected tcp://HOST:PORT (or tls://, ws://, wss://), e.g. tcp://10.0.0.5:8786"


def check_scheduler_address(address: str) -> str:
    """``address`` if a client can connect to a scheduler there; else :class:`CampaignError`
    (one line naming the address and what is allowed). An address without a scheme is TCP, as
    Dask reads it."""
    from distributed.comm.addressing import parse_address, parse_host_port

    try:
        scheme, location = parse_address(address, strict=False)
    except (ValueError, TypeError):
        raise CampaignError(f"--scheduler {address!r}: not a scheduler address; {_EXPECTED}") from None
    if scheme not in SCHEDULER_SCHEMES:
        raise CampaignError(f"--scheduler {address!r}: the scheme {scheme}:// cannot reach a scheduler; {_EXPECTED}")
    try:
        host, port = parse_host_port(location)
    except (ValueError, TypeError):
        raise CampaignError(f"--scheduler {address!r}: not a scheduler address; {_EXPECTED}") from None
    if not host or not 0 < int(port) < 65536:
        raise CampaignError(f"--scheduler {address!r}: needs a host and a port from 1 to 65535; {_EXPECTED}")
    return address


def check_dashboard_address(address: str | None) -> str | None:
    """``address`` if the local cluster's dashboard can listen there (``HOST:PORT``, ``:PORT``
    for every interface, ``none`` or None for no dashboard); else :class:`CampaignError`."""
    if address is None or address.lower() == "none":
        return None
    match = re.fullmatch(r"(\[[0-9A-Fa-f:.]+\]|[\w.-]*):(\d{1,5})", address)
    if not match or int(match.group(2)) > 65535:
        raise CampaignError(
            f"--dashboard {address!r}: expected HOST:PORT (e.g. 127.0.0.1:8787, 0.0.0.0:8787 for every "
            "machine that can reach this one, port 0 for a free one) or none"
        )
    return address


def connect_timeout() -> float:
    """Seconds a scheduler has to answer: Dask's ``distributed.comm.timeouts.connect``."""
    import dask
    from dask.utils import parse_timedelta

    return float(parse_timedelta(dask.config.get("distributed.comm.timeouts.connect"), default="seconds"))


def ask_scheduler(address: str, timeout: float) -> dict:
    """The identity of the scheduler at ``address``, or :class:`CampaignError` within ``timeout``
    seconds: refused, silent (Dask's own client would wait for its handshake for ever), or not a
    Dask scheduler."""
    from distributed.core import rpc

    async def identity():
        async with rpc(address, timeout=timeout) as scheduler:
            return await scheduler.identity()

    outcome: dict = {}

    def ask():
        try:
            outcome["reply"] = asyncio.run(asyncio.wait_for(identity(), timeout))
        except Exception as exc:
            outcome["error"] = exc

    # on a thread of its own, as the caller may be inside an event loop (a notebook); a daemon,
    # and joined in short waits, so that Ctrl-C stops the command at once
    thread = threading.Thread(target=ask, daemon=True, name="fuzzyftc-scheduler-probe")
    thread.start()
    while thread.is_alive():
        thread.join(0.1)
    error = outcome.get("error")
    if isinstance(error, TimeoutError):
        raise CampaignError(
            f"--scheduler {address}: no answer from a Dask scheduler within {timeout:g} s "
            "(distributed.comm.timeouts.connect)"
        )
    if isinstance(error, OSError):
        raise CampaignError(f"--scheduler {address}: cannot connect: {exception_line(error)}")
    if error is not None:  # it answered, but not in Dask's protocol
        raise CampaignError(f"--scheduler {address}: not a Dask scheduler ({exception_line(error)})")
    reply = outcome.get("reply")
    kind = reply.get("type") if isinstance(reply, dict) else None
    if not isinstance(reply, dict) or kind != "Scheduler":
        raise CampaignError(f"--scheduler {address}: a Dask {kind or 'peer'} answers there, not a scheduler")
    return reply


@contextmanager
def _children_ignore_interrupts():
    """SIGINT ignored while the local cluster starts its worker processes, which keep it (Python
    keeps an ignored SIGINT); a Ctrl-C in that second or so is lost. Only the main thread can
    change a signal's handler: elsewhere this does nothing."""
    if threading.current_thread() is not threading.main_thread():
        yield
        return
    previous = signal.signal(signal.SIGINT, signal.SIG_IGN)
    try:
        yield
    finally:
        signal.signal(signal.SIGINT, previous)


@contextmanager
def dask_client(scheduler: str | None = None, workers: int | None = None, dashboard: str | None = DEFAULT_DASHBOARD):
    """A ``distributed.Client``: on an existing scheduler (waiting for ``workers`` to join), or on
    an embedded ``LocalCluster`` of ``workers`` processes (default: one per core), one thread each,
    its dashboard at ``dashboard`` (``HOST:PORT``; None: no dashboard)."""
    from distributed import Client, LocalCluster
    from distributed.gc import disable_gc_diagnosis

    if scheduler:
        check_scheduler_address(scheduler)
        timeout = connect_timeout()
        ask_scheduler(scheduler, timeout)
        try:
            client = Client(scheduler, timeout=timeout)
        except (OSError, TimeoutError) as exc:
            raise CampaignError(f"--scheduler {scheduler}: cannot connect: {exception_line(exc)}") from None
        try:
            client.wait_for_workers(workers or 1, timeout=120)
        except TimeoutError:
            client.close()
            raise CampaignError(f"--scheduler {scheduler}: fewer than {workers or 1} workers joined in 120 s") from None
        with client:
            yield client
        return
    n = workers or os.cpu_count() or 1
    dashboard = check_dashboard_address(dashboard)
    with _children_ignore_interrupts():
        cluster = LocalCluster(
            n_workers=n,
            threads_per_worker=1,
            processes=True,
            # the workers' own logs: a task's error reaches the client as its exception; what the
            # workers log at ERROR is the race of heartbeats against the closing scheduler at the
            # end of every command (a 30-line traceback on the user's terminal)
            silence_logs=logging.CRITICAL,
            # without a dashboard the scheduler still serves its health routes, by default on 8787
            dashboard_address=dashboard or DEFAULT_DASHBOARD,
            scheduler_kwargs={"dashboard": dashboard is not None},
        )
    # The scheduler, in this process, times every garbage collection in a gc callback; a Ctrl-C
    # that lands in it is an exception ignored there, and the command went on as if none came
    disable_gc_diagnosis(force=True)
    with cluster, Client(cluster) as client:
        yield client

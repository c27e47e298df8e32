"""Running a campaign on Dask distributed: one task per chunk, results written as tasks finish.

Each task (:func:`~.tasks.simulate_chunk`) builds its chunk's scenarios and runs them through
:func:`fuzzyftc.simulate_batch` (``keep="metrics"``, one thread: Dask gives each worker process one
core), and returns the chunk's rows as a small Arrow table. The client keeps a bounded number
of tasks in flight, writes each finished part atomically and records it
(:class:`~fuzzyftc.campaigns.storage.ResultStore`), so that memory stays flat in the number of runs
and a stop loses only the chunks in flight. Tasks are pure (a chunk's rows depend on the plan and
the chunk index only), so Dask reruns a chunk whose worker died on another worker.

By default the campaign starts an embedded ``LocalCluster``: one worker process per core, one
thread each. ``scheduler="tcp://host:8786"`` uses an existing cluster (``dask scheduler`` and
``dask worker`` started separately, see docs/campaigns.md). :mod:`.cluster` makes either.
"""

from __future__ import annotations

import time
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path
from typing import TYPE_CHECKING

from .cluster import DEFAULT_DASHBOARD, dask_client
from .spec import CampaignError
from .storage import ResultStore
from .tasks import simulate_chunk

if TYPE_CHECKING:  # pragma: no cover
    from .plan import CampaignPlan

#: seconds between two looks at the cluster's size (the number of tasks kept in flight follows it)
IN_FLIGHT_REFRESH = 5.0


class CampaignFailed(CampaignError):
    """A campaign stopped by a chunk that failed (not by bad input); ``resume`` continues it."""


def _error_text(exc: BaseException) -> str:
    return f"{type(exc).__name__}: {exc}"


@dataclass
class CampaignProgress:
    """What :func:`run_campaign` reports as it goes, and at the end."""

    total_runs: int
    done_runs: int = 0
    skipped_runs: int = 0  # done before a resume
    diverged: int = 0
    errors: int = 0
    dashboard: str | None = None
    workers: int = 0
    seconds: float = 0.0
    versions_changed: dict | None = None  # package -> (version before, now), on a resume
    rejected: dict[str, str] | None = None  # on a resume: the parts that did not verify (computed again), and why

    @property
    def failures(self) -> int:
        return self.diverged + self.errors


def _in_flight(threads: int) -> int:
    """Tasks to keep submitted: two per worker thread (one running, one queued behind it, so that
    no worker waits for the client) and two spare; bounded, so memory does not grow with runs."""
    return 2 * max(1, threads) + 2


def run_campaign(
    plan: CampaignPlan,
    out: str | Path,
    *,
    scheduler: str | None = None,
    workers: int | None = None,
    resume: bool = False,
    dashboard: str | None = DEFAULT_DASHBOARD,
    on_start: Callable[[CampaignProgress], None] | None = None,
    on_chunk: Callable[[CampaignProgress, int], None] | None = None,
) -> CampaignProgress:
    """Run the chunks of ``plan`` that ``out`` does not hold yet.

    Parameters
    ----------
    plan : CampaignPlan
        From :func:`fuzzyftc.campaigns.load_plan`.
    out : path
        The results folder (created; with ``resume``, one that holds this campaign).
    scheduler : str, optional
        Address of an existing Dask scheduler; default: an embedded LocalCluster.
    workers : int, optional
        LocalCluster: worker processes (default: one per core). Existing scheduler: wait until
        this many workers have joined (default 1).
    resume : bool
        Continue a stopped campaign: compute only the chunks whose part is missing or does not
        verify (:meth:`~fuzzyftc.campaigns.storage.ResultStore.verify`).
    dashboard : str or None
        LocalCluster: where its Dask dashboard listens (``HOST:PORT``; default: this machine
        only, a free port; None: no dashboard).
    on_start, on_chunk : callable, optional
        Called once the cluster is up, and after each part is written (with its run count).

    Raises
    ------
    CampaignError
        A folder of another campaign (or in use by another process), an unreachable scheduler,
        or a chunk that failed (its worker died too often); the parts written so far stay, and
        ``resume`` continues.
    """
    with ResultStore(out) as store:  # holds the folder's lock until the campaign ends
        return _run_chunks(plan, store, store.open(plan, resume), scheduler, workers, dashboard, on_start, on_chunk)


def _run_chunks(
    plan: CampaignPlan,
    store: ResultStore,
    done: set[int],
    scheduler: str | None,
    workers: int | None,
    dashboard: str | None,
    on_start: Callable[[CampaignProgress], None] | None,
    on_chunk: Callable[[CampaignProgress, int], None] | None,
) -> CampaignProgress:
    """:func:`run_campaign` once its folder is open: the chunks not in ``done``, on Dask."""
    from distributed import as_completed

    progress = CampaignProgress(
        total_runs=plan.n_runs,
        skipped_runs=sum(len(plan.chunk_runs(c)) for c in done),
        versions_changed=store.versions_changed,
        rejected=store.rejected,
    )
    if len(done) == plan.n_chunks:
        if on_start:
            on_start(progress)
        return progress
    todo = (c for c in range(plan.n_chunks) if c not in done)  # counted, never listed: a chunk index at a time
    start = time.perf_counter()
    with dask_client(scheduler, workers, dashboard) as client:
        progress.dashboard = client.dashboard_link if scheduler or dashboard else None
        progress.workers = sum(client.nthreads().values())
        if on_start:
            on_start(progress)
        pending = iter(todo)
        chunk_of = {}
        in_flight, looked = _in_flight(progress.workers), time.perf_counter()

        def submit(tasks):
            nonlocal in_flight, looked
            if time.perf_counter() - looked > IN_FLIGHT_REFRESH:  # workers may have joined or left
                in_flight, looked = _in_flight(sum(client.nthreads().values())), time.perf_counter()
            for chunk in pending:
                future = client.submit(
                    simulate_chunk, plan, chunk, key=f"fuzzyftc-{plan.hash[:16]}-chunk-{chunk}", pure=True
                )
                chunk_of[future.key] = chunk
                tasks.add(future)
                if tasks.count() >= in_flight:
                    return

        tasks = as_completed()
        submit(tasks)
        for future in tasks:
            chunk = chunk_of.pop(future.key)
            try:
                table = future.result()
            except Exception as exc:
                raise CampaignFailed(
                    f"chunk {chunk} (runs {plan.chunk_runs(chunk).start} to "
                    f"{plan.chunk_runs(chunk).stop - 1}) failed: {_error_text(exc)}; the "
                    f"{len(store.done)} chunks done are stored, continue with --resume"
                ) from None
            future.release()
            store.write_part(chunk, table)
            progress.done_runs += table.num_rows
            progress.errors += table.num_rows - table.column("error").null_count
            progress.diverged += sum(1 for v in table.column("diverged_at").to_pylist() if v is not None)
            progress.seconds = time.perf_counter() - start
            if on_chunk:
                on_chunk(progress, table.num_rows)
            submit(tasks)
    progress.seconds = time.perf_counter() - start
    return progress

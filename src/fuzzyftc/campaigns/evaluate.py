"""Running a list of runs on the campaign's Dask cluster and returning their metric rows.

A campaign file expands into its runs itself (:mod:`.plan`); a tuner builds its runs one batch at
a time (each candidate's parameters applied to every training scenario). This is the entry for
the second case: the runs are given as raw scenario mappings (as read from TOML, overrides
applied), cut into chunks, and each chunk is one Dask task that validates its scenarios and runs
them through :func:`fuzzyftc.simulate_batch` on one thread, as a campaign's chunks do
(:func:`.tasks.simulate_chunk`). Rows come back in the order of the runs, whatever order the tasks
finish in, so the result depends on the runs only.

::

    from fuzzyftc.campaigns import RunEvaluator
    with RunEvaluator(workers=2) as evaluator:          # an embedded LocalCluster (or scheduler=...)
        rows = evaluator.evaluate([raw1, raw2, ...])    # pandas.DataFrame, one row per run

A row holds ``run`` (the index in the list), ``name``, ``seed``, ``outcome``, ``bounded``,
``diverged_at``, ``error`` (what a run raised, its scenario's validation message included, or the
plant failure inside the loop; else null) and every metric of :func:`fuzzyftc.metrics_frame`.
With ``measure``, the task keeps the whole trajectories (``keep="full"``) and adds the columns
``measure(result)`` returns; it must be a module-level function so that Dask can send it.
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from contextlib import ExitStack
from typing import TYPE_CHECKING, Any

from .cluster import DEFAULT_DASHBOARD, dask_client
from .tasks import simulate_runs

if TYPE_CHECKING:  # pragma: no cover
    import pandas as pd


#: runs per Dask task unless told otherwise: about a tenth of a second of the paper's loop
DEFAULT_CHUNK = 16


class RunEvaluator:
    """Runs lists of scenarios on a Dask cluster, one task per chunk; a context manager that
    starts the cluster (:func:`fuzzyftc.campaigns.cluster.dask_client`) once for every batch.

    Parameters
    ----------
    scheduler : str, optional
        Address of an existing Dask scheduler; default: an embedded LocalCluster.
    workers : int, optional
        LocalCluster: worker processes (default: one per core); scheduler: wait for this many.
    chunk : int
        Runs per task.
    modules : tuple of str
        Modules or ``.py`` files that register plants or controllers, imported on every worker.
    client : distributed.Client, optional
        A client to use instead of starting one (it is not closed).
    dashboard : str or None
        LocalCluster: where its Dask dashboard listens (``HOST:PORT``; default: this machine
        only, a free port; None: no dashboard).
    """

    def __init__(
        self,
        *,
        scheduler: str | None = None,
        workers: int | None = None,
        chunk: int = DEFAULT_CHUNK,
        modules: tuple[str, ...] = (),
        client=None,
        dashboard: str | None = DEFAULT_DASHBOARD,
    ):
        if chunk < 1:
            raise ValueError(f"chunk = {chunk}: must be >= 1")
        self.scheduler, self.workers, self.chunk, self.modules = scheduler, workers, chunk, tuple(modules)
        self.client = client
        self.dashboard_address = dashboard
        self._stack = ExitStack()
        self.simulated = 0  # runs this evaluator has sent to the engine

    def __enter__(self) -> RunEvaluator:
        if self.client is None:
            self.client = self._stack.enter_context(dask_client(self.scheduler, self.workers, self.dashboard_address))
        return self

    def __exit__(self, *exc) -> None:
        self._stack.close()

    @property
    def dashboard(self) -> str | None:
        """The Dask dashboard's address, or None."""
        if self.scheduler is None and self.dashboard_address is None:
            return None  # a local cluster without one
        return getattr(self.client, "dashboard_link", None)

    def evaluate(self, raws: Sequence[dict], measure: Callable[[Any], dict] | None = None) -> pd.DataFrame:
        """One row per raw scenario of ``raws``, in their order (see the module docstring)."""
        import pandas as pd

        if self.client is None:
            raise RuntimeError("RunEvaluator: use it in a with block (it starts the cluster)")
        indexed = list(enumerate(raws))
        chunks = [indexed[j : j + self.chunk] for j in range(0, len(indexed), self.chunk)]
        futures = [self.client.submit(simulate_runs, chunk, self.modules, measure, pure=False) for chunk in chunks]
        rows = [row for future in futures for row in future.result()]
        self.simulated += len(rows)
        return pd.DataFrame(rows)

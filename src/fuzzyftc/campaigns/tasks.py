"""The Dask tasks of campaigns, tuning and studies: what a worker runs (never the client).

:func:`simulate_chunk` runs one chunk of a campaign's plan into its rows; :func:`simulate_runs`
runs a list of raw scenarios (the tuner's and the study's batches). Both import the user's
modules first (once per process: a remote worker needs the same paths) and run their scenarios
as one batch on the worker's thread, a run that raises becoming a row with its error text.
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from typing import TYPE_CHECKING, Any

if TYPE_CHECKING:  # pragma: no cover
    import pyarrow as pa

    from ..simulation.engine import Keep
    from .plan import CampaignPlan


def import_modules(modules) -> None:
    """Import the modules or ``.py`` files that register a campaign's plants or controllers
    (once per process; on a remote worker the same path must exist)."""
    from ..modules import import_user_module

    for spec in modules:
        import_user_module(spec)


def simulate_each(scenarios: dict, errors: dict, keep: Keep = "metrics") -> dict:
    """Run ``scenarios`` (index -> validated scenario) as one batch on one thread; a run that
    raises (a user's plant, say) is found by running them one by one and lands in ``errors``
    (index -> text). Returns index -> result."""
    from ..simulation import simulate_batch

    runs = list(scenarios)
    try:
        return dict(zip(runs, simulate_batch([scenarios[r] for r in runs], keep=keep, workers=1)))
    except Exception:
        results = {}
        for run in runs:
            try:
                results[run] = simulate_batch([scenarios[run]], keep=keep, workers=1)[0]
            except Exception as exc:
                errors[run] = f"{type(exc).__name__}: {exc}"
        return results


def simulate_chunk(plan: CampaignPlan, chunk: int) -> pa.Table:
    """Chunk ``chunk``'s rows (the Dask task). A run whose scenario is invalid or whose simulation
    raises is a row with its error text; a diverged run is a row with its ``diverged_at``."""
    from ..scenarios import ScenarioError
    from .storage import chunk_table

    import_modules(plan.modules)
    points = [plan.run_point(run) for run in plan.chunk_runs(chunk)]
    scenarios, errors = {}, {}
    for point in points:
        try:
            scenarios[point.run] = plan.scenario(point)
        except ScenarioError as exc:
            errors[point.run] = str(exc)
    summaries = simulate_each(scenarios, errors)
    return chunk_table(plan, points, summaries, errors)


def simulate_runs(
    runs: Sequence[tuple[int, dict]], modules: tuple[str, ...] = (), measure: Callable[[Any], dict] | None = None
) -> list[dict]:
    """The Dask task: rows of the runs ``(index, raw scenario)``, in order."""
    from ..scenarios import ScenarioError
    from ..scenarios.loader import validate_scenario
    from ..simulation import metrics_frame

    import_modules(modules)
    scenarios, errors = {}, {}
    for index, raw in runs:
        try:
            scenarios[index] = validate_scenario(raw, f"run {index}")
        except ScenarioError as exc:
            errors[index] = str(exc)
    results = simulate_each(scenarios, errors, keep="full" if measure else "metrics")
    done = [index for index, _ in runs if index in results]
    frame = metrics_frame([results[index] for index in done]).drop(columns="scenario", errors="ignore")
    metric_rows = dict(zip(done, frame.to_dict("records")))
    rows = []
    for index, raw in runs:
        row = {"run": index, "name": raw.get("name"), "seed": raw.get("seed")}
        metrics = metric_rows.get(index, {})
        failure = metrics.pop("failure", None)
        row.update(
            {
                "outcome": metrics.pop("outcome", None),
                "bounded": metrics.pop("bounded", None),
                "diverged_at": metrics.pop("diverged_at", None),
                "error": errors.get(index) or failure,
            }
        )
        row.update(metrics)
        if measure is not None and index in results:
            row.update(measure(results[index]))
        rows.append(row)
    return rows

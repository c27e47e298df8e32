"""Campaigns: thousands to millions of seeded runs of one base scenario, on Dask, resumable, reported.

::

    from fuzzyftc.campaigns import load_plan, run_campaign, load_results, write_report
    plan = load_plan("campaign.toml")
    run_campaign(plan, "out/campaign")            # an embedded LocalCluster, one process per core
    frame = load_results("out/campaign")          # one row per run
    write_report("out/campaign")                  # out/campaign/report.html

A list of runs built elsewhere (a tuner's candidates) runs on the same cluster through
:class:`RunEvaluator` (:mod:`.evaluate`), which returns their metric rows.

The modules: :mod:`.spec` (the campaign file), :mod:`.plan` (runs, seeds, scenarios),
:mod:`.run` (Dask execution), :mod:`.cluster` (the Dask cluster), :mod:`.storage` (Parquet parts and the manifest),
:mod:`.report` (the HTML report), :mod:`.evaluate` (lists of runs), :mod:`.cli` (``fuzzyftc campaign ...``).
"""

from typing import TYPE_CHECKING

from ..lazy_imports import lazy_entries

if TYPE_CHECKING:  # the same names for static readers (type checkers, the API reference)
    from .evaluate import RunEvaluator
    from .plan import CampaignPlan, RunPoint, load_plan, plan_from_manifest, run_streams
    from .report import write_report
    from .run import run_campaign
    from .spec import CampaignError
    from .storage import load_results, read_manifest

# imported on first use (fuzzyftc.lazy_imports): `fuzzyftc run` does not load what this package needs
__getattr__ = lazy_entries(
    __name__,
    {
        "RunEvaluator": "evaluate",
        "CampaignPlan": "plan",
        "RunPoint": "plan",
        "load_plan": "plan",
        "plan_from_manifest": "plan",
        "run_streams": "plan",
        "write_report": "report",
        "run_campaign": "run",
        "CampaignError": "spec",
        "load_results": "storage",
        "read_manifest": "storage",
    },
)

__all__ = [
    "CampaignError",
    "CampaignPlan",
    "RunPoint",
    "load_plan",
    "load_results",
    "plan_from_manifest",
    "read_manifest",
    "RunEvaluator",
    "run_campaign",
    "run_streams",
    "write_report",
]

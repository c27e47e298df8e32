"""Writing one run to a folder: trajectory (CSV, Parquet), metrics (JSON), figure, resolved scenario."""

from __future__ import annotations

import json
from pathlib import Path

from .metrics import to_json_ready
from .scenarios import dump_scenario

FILES = ("trajectory.csv", "trajectory.parquet", "metrics.json", "figure.png", "scenario.toml")


def write_run(result, out_dir: str | Path) -> Path:
    """Write ``result`` into ``out_dir`` (created if needed); returns the folder."""
    from .plotting import plot_result

    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    frame = result.to_pandas()
    frame.to_csv(out / "trajectory.csv", index=False, float_format="%.10g")
    frame.to_parquet(out / "trajectory.parquet", index=False)
    (out / "metrics.json").write_text(json.dumps(to_json_ready(result.metrics()), indent=2) + "\n")
    (out / "scenario.toml").write_text(dump_scenario(result.scenario))
    plot_result(result, path=out / "figure.png")
    return out

"""A campaign's results folder: one Parquet part per chunk, each written atomically, and a manifest.

::

    DIR/manifest.json            campaign hash and identity, package versions, chunks done
    DIR/results/part-000000.parquet ...   one row per run of chunk 0, ...
    DIR/report.html

A row holds ``run``, ``replication``, ``seed``, one column per axis named by its key, ``bounded``,
``diverged_at``, ``error`` (the text of what a run raised, else null) and every metric of
:func:`fuzzyftc.metrics_frame` (``y1.rmse``, ``u2.chattering``, ...; null for a run that raised).

A part is written to a temporary file, flushed to disk (``fsync``) and renamed into place, so a
part that exists is complete: the parts are what is done, and the manifest's ``chunks_done``
records them. A stop, even ``SIGKILL``, loses at most the chunks in flight.
"""

from __future__ import annotations

import json
import os
import platform
import re
import time
from importlib import metadata
from pathlib import Path
from typing import TYPE_CHECKING, Any

from .spec import CampaignError

if TYPE_CHECKING:  # pragma: no cover
    import pandas as pd
    import pyarrow as pa

    from .plan import CampaignPlan, RunPoint

MANIFEST = "manifest.json"
RESULTS = "results"
FORMAT = 1
PART = re.compile(r"^part-(\d+)\.parquet$")
#: the columns before the axes and metrics
RUN_COLUMNS = ("run", "replication", "seed")
STATUS_COLUMNS = ("outcome", "bounded", "diverged_at", "error")
VERSIONED = ("fuzzyftc", "numpy", "numba", "scipy", "pydantic", "pyarrow", "dask", "distributed")


def package_versions() -> dict[str, str]:
    versions = {"python": platform.python_version()}
    for name in VERSIONED:
        try:
            versions[name] = metadata.version(name)
        except metadata.PackageNotFoundError:  # pragma: no cover
            versions[name] = "not installed"
    return versions


def write_atomic(path: Path, data: bytes) -> None:
    """Write ``data`` to ``path`` so that ``path`` is either absent, or complete and on disk."""
    tmp = path.with_name(f".{path.name}.{os.getpid()}.tmp")
    with open(tmp, "wb") as f:
        f.write(data)
        f.flush()
        os.fsync(f.fileno())
    os.replace(tmp, path)
    directory = os.open(path.parent, os.O_RDONLY)
    try:  # the rename itself reaches the disk
        os.fsync(directory)
    finally:
        os.close(directory)


def _ranges(chunks) -> list[list[int]]:
    """``{0, 1, 2, 5}`` -> ``[[0, 2], [5, 5]]`` (inclusive ranges, so the manifest stays small)."""
    out: list[list[int]] = []
    for c in sorted(chunks):
        if out and c == out[-1][1] + 1:
            out[-1][1] = c
        else:
            out.append([c, c])
    return out


def _diff(old: Any, new: Any, where: str = "") -> list[str]:
    """Dotted keys at which two JSON-like values differ."""
    if isinstance(old, dict) and isinstance(new, dict):
        keys = list(old) + [k for k in new if k not in old]
        return [d for k in keys for d in _diff(old.get(k), new.get(k), f"{where}.{k}" if where else str(k))]
    if isinstance(old, list) and isinstance(new, list) and len(old) == len(new):
        return [d for j, (a, b) in enumerate(zip(old, new)) for d in _diff(a, b, f"{where}[{j}]")]
    return [] if old == new else [where or "(the whole campaign)"]


class ResultStore:
    """The results folder of one campaign."""

    def __init__(self, out: str | Path):
        self.out = Path(out)
        self.results = self.out / RESULTS
        self.manifest_path = self.out / MANIFEST
        self.manifest: dict = {}
        self.done: set[int] = set()
        self.versions_changed: dict[str, tuple] = {}  # package -> (before, now), on resume

    def part_path(self, chunk: int) -> Path:
        return self.results / f"part-{chunk:06d}.parquet"

    def parts(self) -> dict[int, Path]:
        """The complete parts on disk, by chunk."""
        if not self.results.is_dir():
            return {}
        return {int(m.group(1)): p for p in self.results.iterdir() if (m := PART.match(p.name))}

    def open(self, plan: CampaignPlan, resume: bool) -> set[int]:
        """Create the folder, or check that it holds this campaign (``resume``); returns the chunks
        already done. Raises :class:`CampaignError` for a folder of another campaign."""
        if self.manifest_path.exists():
            if not resume:
                raise CampaignError(
                    f"{self.out} already holds a campaign ({MANIFEST}); continue it with --resume "
                    f"or choose another --out"
                )
            self.manifest = read_manifest(self.out)
            if self.manifest["campaign_hash"] != plan.hash:
                changed = _diff(self.manifest["identity"], plan.identity())
                raise CampaignError(
                    f"{self.out} holds another campaign: its hash is {self.manifest['campaign_hash'][:12]}, this "
                    f"file's is {plan.hash[:12]} (changed: {', '.join(changed[:6])}"
                    f"{', ...' if len(changed) > 6 else ''}); refusing to mix their results. Run the changed "
                    f"campaign with another --out"
                )
            for stale in self.results.glob(".*.tmp"):  # a part being written when the campaign stopped
                stale.unlink()
            self.done = set(self.parts())
        else:
            if self.parts():
                raise CampaignError(
                    f"{self.results} holds parts but {self.out} has no {MANIFEST}; choose another --out"
                )
            self.results.mkdir(parents=True, exist_ok=True)
            self.manifest = {
                "format": FORMAT,
                "campaign_hash": plan.hash,
                "name": plan.spec.name,
                "base_label": plan.base_label,
                "runs": plan.n_runs,
                "chunk": plan.spec.chunk,
                "chunks": plan.n_chunks,
                "axes": plan.axis_keys,
                "created": time.strftime("%Y-%m-%dT%H:%M:%S%z"),
                "identity": plan.identity(),
            }
        versions = package_versions()
        earlier = self.manifest.get("versions")
        self.versions_changed = (
            {k: (earlier.get(k), v) for k, v in versions.items() if earlier.get(k) != v} if earlier else {}
        )
        if self.versions_changed:  # recorded, not refused: the parts say which versions wrote them
            self.manifest.setdefault("earlier_versions", []).append(earlier)
        self.manifest["versions"] = versions
        self._write_manifest()
        return set(self.done)

    def write_part(self, chunk: int, table: pa.Table) -> None:
        """Write chunk ``chunk``'s rows atomically and record it in the manifest."""
        import pyarrow as pa
        import pyarrow.parquet as pq

        sink = pa.BufferOutputStream()
        pq.write_table(table, sink)
        write_atomic(self.part_path(chunk), sink.getvalue().to_pybytes())
        self.done.add(chunk)
        self._write_manifest()

    def _write_manifest(self) -> None:
        self.manifest["chunks_done"] = _ranges(self.done)
        self.manifest["complete"] = len(self.done) == self.manifest["chunks"]
        self.manifest["updated"] = time.strftime("%Y-%m-%dT%H:%M:%S%z")
        write_atomic(self.manifest_path, (json.dumps(self.manifest, indent=1, default=str) + "\n").encode())


def read_manifest(out: str | Path) -> dict:
    """The manifest of the campaign results in ``out`` (``CampaignError`` if it is not one)."""
    path = Path(out) / MANIFEST
    if not path.is_file():
        raise CampaignError(f"{out}: not a campaign results folder (no {MANIFEST})")
    try:
        manifest = json.loads(path.read_text("utf-8"))
    except json.JSONDecodeError as exc:
        raise CampaignError(f"{path}: not valid JSON: {exc}") from None
    if manifest.get("format") != FORMAT:
        raise CampaignError(f"{path}: format {manifest.get('format')!r}; this fuzzyftc reads format {FORMAT}")
    return manifest


def chunk_table(
    plan: CampaignPlan, points: list[RunPoint], summaries: dict[int, Any], errors: dict[int, str]
) -> pa.Table:
    """The rows of a chunk: ``summaries`` maps a run to its :class:`~fuzzyftc.RunSummary`,
    ``errors`` a run that raised to the error's text (its metrics are null)."""
    import pyarrow as pa

    from ..simulation import metrics_frame

    runs = [p.run for p in points]
    simulated = [r for r in runs if r in summaries]
    metrics = metrics_frame([summaries[r] for r in simulated]).drop(columns="scenario", errors="ignore")
    position = {run: j for j, run in enumerate(simulated)}
    # one row per run, in order; a null position (a run that raised) takes a row of nulls
    metrics = pa.Table.from_pandas(metrics, preserve_index=False).take(
        pa.array([position.get(r) for r in runs], pa.int64())
    )
    kinds = plan.axis_kinds()
    columns = {
        "run": pa.array(runs, pa.int64()),
        "replication": pa.array([p.replication for p in points], pa.int64()),
        "seed": pa.array([p.seed for p in points], pa.int64()),
    }
    for key, values in zip(plan.axis_keys, zip(*[plan.columns(p).values() for p in points])):
        columns[key] = pa.array(list(values), _axis_type(kinds[key]))
    status = {"outcome": pa.string(), "bounded": pa.bool_(), "diverged_at": pa.float64()}
    for name, kind in status.items():
        columns[name] = metrics.column(name).cast(kind) if name in metrics.column_names else pa.nulls(len(runs), kind)
    # a run that raised, or whose plant failed inside the loop (outcome plant_error), says why
    failures = metrics.column("failure").to_pylist() if "failure" in metrics.column_names else [None] * len(runs)
    columns["error"] = pa.array([errors.get(r) or failure for r, failure in zip(runs, failures)], pa.string())
    for name in metrics.column_names:
        if name not in status and name != "failure":
            column = metrics.column(name)
            columns[name] = column if column.type in (pa.bool_(), pa.float64()) else column.cast(pa.float64())
    return pa.table(columns)


def _axis_type(kind: str):
    import pyarrow as pa

    return {"bool": pa.bool_(), "int": pa.int64(), "float": pa.float64()}.get(kind, pa.string())


def load_results(out: str | Path) -> pd.DataFrame:
    """Every row of a campaign's results, ordered by run: ``run``, ``replication``, ``seed``, the
    axes, ``bounded``, ``diverged_at``, ``error``, then the metrics by name.

    The parts are read with DuckDB with their columns united by name (runs of different
    controller kinds have different metrics); a metric a run does not have is null.
    """
    import duckdb

    manifest = read_manifest(out)
    parts = sorted(ResultStore(out).parts().items())
    leading = [*RUN_COLUMNS, *manifest["axes"], *STATUS_COLUMNS]
    if not parts:
        import pandas as pd

        return pd.DataFrame(columns=leading)
    files = [str(path) for _, path in parts]
    with duckdb.connect() as con:
        frame = con.execute("SELECT * FROM read_parquet(?, union_by_name = true) ORDER BY run", [files]).df()
    metrics = sorted(c for c in frame.columns if c not in leading)
    return frame[leading + metrics]

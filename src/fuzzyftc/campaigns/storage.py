"""A campaign's results folder: one Parquet part per chunk, each recorded and written atomically, and a manifest.

::

    DIR/.fuzzyftc-output         the marker: a campaign's folder (fuzzyftc.outputs.prepare_in_place_folder)
    DIR/.fuzzyftc-lock           locked by the process that runs the campaign (fuzzyftc.outputs.folder_lock)
    DIR/manifest.json            campaign hash and identity, package versions, chunks done
    DIR/parts.jsonl              one line per part written: chunk, rows, bytes, SHA-256, campaign hash
    DIR/results/part-000000.parquet ...   one row per run of chunk 0, ...
    DIR/report.html

A row holds ``run``, ``replication``, ``seed``, one column per axis named by its key, ``bounded``,
``diverged_at``, ``error`` (the text of what a run raised, else null) and every metric of
:func:`fuzzyftc.metrics_frame` (``y1.rmse``, ``u2.chattering``, ...; null for a run that raised).

A part's record is appended to ``parts.jsonl`` and flushed to disk (``fsync``) before the part
is written to a temporary file, flushed and renamed into place, so a part that exists is complete
and recorded; a stop, even ``SIGKILL``, loses at most the chunks in flight. The record is a log
appended to, not a field of ``manifest.json``, so that recording a part costs the same whatever
the number of parts. Nothing on disk is trusted: a part is read (by ``--resume``, the report,
:func:`load_results`) only if it is a regular file named as its chunk's part, recorded for this
campaign with its size and SHA-256, and its bytes give that SHA-256 (:meth:`ResultStore.verify`);
``--resume`` computes again every chunk whose part is missing or does not verify.
"""

from __future__ import annotations

import contextlib
import hashlib
import json
import os
import platform
import re
import stat
import time
from importlib import metadata
from pathlib import Path
from typing import TYPE_CHECKING, Any, Literal

from pydantic import BaseModel, ConfigDict, Field, ValidationError

from .spec import CampaignError, digest

if TYPE_CHECKING:  # pragma: no cover
    import pandas as pd
    import pyarrow as pa

    from .plan import CampaignPlan, RunPoint

MANIFEST = "manifest.json"
PART_LOG = "parts.jsonl"
RESULTS = "results"
FORMAT = 2  # 2: parts recorded with their SHA-256 in parts.jsonl, modules by their content
PART = re.compile(r"^part-(\d+)\.parquet$")
#: the columns before the axes and metrics
RUN_COLUMNS = ("run", "replication", "seed")
STATUS_COLUMNS = ("outcome", "bounded", "diverged_at", "error")
VERSIONED = ("fuzzyftc", "numpy", "numba", "scipy", "pydantic", "pyarrow", "dask", "distributed")
MAX_MANIFEST_BYTES = 64 * 1024 * 1024  # a manifest is a few kB; its base scenario at most a few MB
_SHA256 = r"^[0-9a-f]{64}$"


class ModuleRecord(BaseModel):
    """A module a campaign imported, as its manifest records it (never imported from there)."""

    model_config = ConfigDict(extra="forbid", strict=True)
    module: str
    sha256: str | None = Field(pattern=_SHA256)


class Identity(BaseModel):
    model_config = ConfigDict(extra="forbid", strict=True)
    campaign: dict[str, Any]
    base: dict[str, Any]
    modules: list[ModuleRecord]


class Manifest(BaseModel):
    """What :func:`read_manifest` checks of ``manifest.json`` (other keys are informative)."""

    model_config = ConfigDict(extra="allow", strict=True)
    format: Literal[2]
    campaign_hash: str = Field(pattern=_SHA256)
    base_label: str
    identity: Identity
    versions: dict[str, str] = Field(default_factory=dict)
    earlier_versions: list[dict[str, Any]] = Field(default_factory=list)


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
    """The results folder of one campaign: a context manager that holds the folder's lock from
    :meth:`open` until it exits (a second process on the folder is refused, naming this one)."""

    def __init__(self, out: str | Path):
        self.out = Path(out)
        self.results = self.out / RESULTS
        self.manifest_path = self.out / MANIFEST
        self.log_path = self.out / PART_LOG
        self.manifest: dict = {}
        self.done: set[int] = set()
        self.rejected: dict[str, str] = {}  # on resume: the entries of results/ that did not verify, and why
        self.versions_changed: dict[str, tuple] = {}  # package -> (before, now), on resume
        self._plan: CampaignPlan | None = None
        self._held = contextlib.ExitStack()
        self._log: int | None = None

    def __enter__(self) -> ResultStore:
        return self

    def __exit__(self, *exc) -> None:
        self.close()

    def close(self) -> None:
        """Release the lock (and the part log)."""
        if self._log is not None:
            os.close(self._log)
            self._log = None
        self._held.close()

    def part_path(self, chunk: int) -> Path:
        return self.results / f"part-{chunk:06d}.parquet"

    def verify(self, plan: CampaignPlan) -> tuple[dict[int, Path], dict[str, str]]:
        """``(chunk -> path of its part, name -> why it is not read)`` of the entries of ``results/``.

        A part verifies if it is a regular file (not a symbolic link) named as its chunk's part, and
        ``parts.jsonl`` records, for this campaign and chunk, its size, its SHA-256 and the chunk's
        row count; anything else there (truncated, empty or garbage parts, parts of another campaign,
        links) is never read."""
        if not self.results.exists():
            return {}, {}
        _check_folder(self.results, f"{self.out}: {RESULTS}/")
        records = read_part_log(self.log_path, plan.hash)
        verified: dict[int, Path] = {}
        rejected: dict[str, str] = {}
        for entry in sorted(os.scandir(self.results), key=lambda e: e.name):
            chunk = _chunk_of(entry.name)
            if chunk is None:
                continue  # a temporary file, or not ours: never read
            reason = None
            if entry.name != self.part_path(chunk).name:
                reason = "not the name this campaign gives a part"
            elif chunk >= plan.n_chunks:
                reason = f"not a chunk of this campaign (it has {plan.n_chunks:,})"
            elif entry.is_symlink():
                reason = "a symbolic link; a part is read only as the file this campaign wrote"
            elif not entry.is_file(follow_symlinks=False):
                reason = "not a file"
            elif chunk not in records:
                reason = f"not recorded in {PART_LOG}"
            else:
                size = entry.stat(follow_symlinks=False).st_size
                expected = len(plan.chunk_runs(chunk))
                wanted = [r for r in records[chunk] if r["bytes"] == size and r["rows"] == expected]
                if not wanted or _file_sha256(Path(entry.path)) not in {r["sha256"] for r in wanted}:
                    reason = "its content is not the one recorded: truncated, replaced, or another campaign's"
            if reason is None:
                verified[chunk] = Path(entry.path)
            else:
                rejected[entry.name] = reason
        return verified, rejected

    def open(self, plan: CampaignPlan, resume: bool) -> set[int]:
        """Create the folder and take its lock, or check that it holds this campaign (``resume``);
        returns the chunks already done (their parts verify). Raises :class:`CampaignError` for a
        folder of another campaign, a folder that is not a campaign's, or a folder in use."""
        from ..outputs import folder_lock, prepare_in_place_folder
        from ..scenarios import ScenarioError

        try:
            prepare_in_place_folder(self.out, "campaign")
            self._held.enter_context(folder_lock(self.out, "runs a campaign in"))
        except CampaignError:
            raise
        except ScenarioError as exc:
            raise CampaignError(str(exc)) from None
        self._plan = plan
        if self.manifest_path.exists() or self.manifest_path.is_symlink():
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
            verified, self.rejected = self.verify(plan)
            for stale in self.results.glob(".*.tmp"):  # a part being written when the campaign stopped
                stale.unlink()
            for name, reason in self.rejected.items():  # computed again; until then nothing unverified is left
                chunk = _chunk_of(name)
                if chunk is not None and chunk < plan.n_chunks and name == self.part_path(chunk).name:
                    _remove_entry(self.results / name)
                    self.rejected[name] = f"{reason}; removed, chunk {chunk} runs again"
                else:
                    self.rejected[name] = f"{reason}; never read"
            self.done = set(verified)
            # the counts are the plan's (the manifest's copies are informative, never trusted)
            self.manifest.update(runs=plan.n_runs, chunk=plan.spec.chunk, chunks=plan.n_chunks, axes=plan.axis_keys)
        else:
            if self.results.exists() or self.results.is_symlink():
                _check_folder(self.results, f"{self.out}: {RESULTS}/")
                if any(PART.match(name) for name in os.listdir(self.results)):
                    raise CampaignError(
                        f"{self.results} holds parts but {self.out} has no {MANIFEST}; choose another --out"
                    )
            self.results.mkdir(exist_ok=True)
            self.manifest = {
                "format": FORMAT,
                "campaign_hash": plan.hash,
                "name": plan.spec.name,
                "base_label": plan.base_label,
                "runs": plan.n_runs,
                "chunk": plan.spec.chunk,
                "chunks": plan.n_chunks,
                "axes": plan.axis_keys,
                "modules": list(plan.modules),
                "created": time.strftime("%Y-%m-%dT%H:%M:%S%z"),
                "identity": plan.identity(),
            }
        self._open_log()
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

    def _open_log(self) -> None:
        """Open ``parts.jsonl`` to append (never through a link); end a line a stop left half-written."""
        try:
            self._log = os.open(
                self.log_path, os.O_RDWR | os.O_APPEND | os.O_CREAT | os.O_NOFOLLOW | os.O_CLOEXEC, 0o644
            )
            if not stat.S_ISREG(os.fstat(self._log).st_mode):
                raise CampaignError(f"{self.log_path}: not a file")
            size = os.fstat(self._log).st_size
            if size and os.pread(self._log, 1, size - 1) != b"\n":
                os.write(self._log, b"\n")
        except OSError as exc:
            raise CampaignError(f"{self.log_path}: cannot be written ({exc.strerror or exc})") from None

    def write_part(self, chunk: int, table: pa.Table) -> None:
        """Record chunk ``chunk``'s part, then write its rows atomically, and note it in the manifest."""
        import pyarrow as pa
        import pyarrow.parquet as pq

        if self._plan is None or self._log is None:
            raise RuntimeError("ResultStore.write_part before open")
        sink = pa.BufferOutputStream()
        pq.write_table(table, sink)
        data = sink.getvalue().to_pybytes()
        record = {
            "chunk": chunk,
            "rows": table.num_rows,
            "bytes": len(data),
            "sha256": hashlib.sha256(data).hexdigest(),
            "campaign": self._plan.hash,
        }
        os.write(self._log, (json.dumps(record) + "\n").encode())
        os.fsync(self._log)  # recorded before it exists: a part on disk is always recorded
        write_atomic(self.part_path(chunk), data)
        self.done.add(chunk)
        self._write_manifest()

    def _write_manifest(self) -> None:
        self.manifest["chunks_done"] = _ranges(self.done)
        self.manifest["complete"] = len(self.done) == self.manifest["chunks"]
        self.manifest["updated"] = time.strftime("%Y-%m-%dT%H:%M:%S%z")
        write_atomic(self.manifest_path, (json.dumps(self.manifest, indent=1, default=str) + "\n").encode())


def _check_folder(path: Path, what: str) -> None:
    if path.is_symlink():
        raise CampaignError(f"{what} is a symbolic link; the results are only read from the campaign's own folder")
    if not path.is_dir():
        raise CampaignError(f"{what} is not a folder")


def _chunk_of(name: str) -> int | None:
    match = PART.match(name)
    return int(match.group(1)) if match else None


def _remove_entry(path: Path) -> None:
    if path.is_dir() and not path.is_symlink():
        raise CampaignError(f"{path}: a folder where a part belongs; remove it and resume again")
    path.unlink()


def _file_sha256(path: Path) -> str:
    with open(os.open(path, os.O_RDONLY | os.O_NOFOLLOW), "rb") as handle:
        return hashlib.file_digest(handle, "sha256").hexdigest()


def read_part_log(path: Path, campaign_hash: str) -> dict[int, list[dict]]:
    """Chunk -> the records of its parts in ``parts.jsonl`` for the campaign ``campaign_hash``; a
    line that is not a whole record of this campaign (a stop in mid-line, garbage) is skipped."""
    records: dict[int, list[dict]] = {}
    if path.is_symlink() or not path.is_file():
        return records
    with open(path, "rb") as handle:
        for line in handle:
            try:
                record = json.loads(line)
            except (ValueError, RecursionError):
                continue
            if (
                isinstance(record, dict)
                and record.get("campaign") == campaign_hash
                and all(type(record.get(k)) is int and record[k] >= 0 for k in ("chunk", "rows", "bytes"))
                and isinstance(record.get("sha256"), str)
            ):
                records.setdefault(record["chunk"], []).append(record)
    return records


def read_manifest(out: str | Path) -> dict:
    """The manifest of the campaign results in ``out``, checked (:class:`Manifest`, and its
    campaign hash against its identity, :func:`.plan.plan_from_manifest`); a one-line
    :class:`CampaignError` if it is not one."""
    from ..scenarios.loader import format_validation_errors

    path = Path(out) / MANIFEST
    if not Path(out).is_dir():
        raise CampaignError(f"{out}: not a campaign results folder (not a folder)")
    if path.is_symlink() or not path.is_file():
        raise CampaignError(f"{out}: not a campaign results folder (no {MANIFEST})")
    try:
        if path.stat().st_size > MAX_MANIFEST_BYTES:
            raise CampaignError(f"{path}: larger than {MAX_MANIFEST_BYTES:,} bytes; not a manifest fuzzyftc wrote")
        manifest = json.loads(path.read_bytes())
    except (ValueError, RecursionError) as exc:  # JSONDecodeError and UnicodeDecodeError are ValueErrors
        raise CampaignError(f"{path}: not valid JSON: {type(exc).__name__}: {str(exc)[:200]}") from None
    except OSError as exc:
        raise CampaignError(f"{path}: cannot be read ({exc.strerror or exc})") from None
    if not isinstance(manifest, dict):
        raise CampaignError(f"{path}: expected a JSON object, got {type(manifest).__name__}")
    if manifest.get("format") != FORMAT:
        raise CampaignError(
            f"{path}: format {str(manifest.get('format'))[:40]!r}; this fuzzyftc reads format {FORMAT} "
            "(a folder of an older fuzzyftc: run its campaign again into a new folder)"
        )
    try:
        Manifest.model_validate(manifest)
    except ValidationError as exc:
        raise CampaignError(format_validation_errors(str(path), exc, Manifest).splitlines()[0]) from None
    if digest(manifest["identity"]) != manifest["campaign_hash"]:
        raise CampaignError(
            f"{path}: campaign_hash {manifest['campaign_hash'][:12]} is not the hash of its identity "
            f"({digest(manifest['identity'])[:12]}): the manifest was edited or damaged; refusing to read this folder"
        )
    return manifest


def chunk_table(
    plan: CampaignPlan, points: list[RunPoint], summaries: dict[int, Any], errors: dict[int, str]
) -> pa.Table:
    """The rows of a chunk: ``summaries`` maps a run to its :class:`~fuzzyftc.RunSummary`,
    ``errors`` a run that raised to the error's text (its metrics are null)."""
    import pyarrow as pa

    from ..metrics import YES_OR_NO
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
        if name in status or name == "failure":
            continue
        column = metrics.column(name)
        if name.rsplit(".", 1)[-1] in YES_OR_NO:
            # a yes or no in every part, also in a chunk where it is unknown on every run (pandas
            # then has floats, NaN, which Arrow would cast to true)
            values = column.to_pylist()
            columns[name] = pa.array([None if v is None or v != v else bool(v) for v in values], pa.bool_())
        else:
            columns[name] = column if column.type == pa.float64() else column.cast(pa.float64())
    return pa.table(columns)


def _axis_type(kind: str):
    import pyarrow as pa

    return {"bool": pa.bool_(), "int": pa.int64(), "float": pa.float64()}.get(kind, pa.string())


def load_results(out: str | Path) -> pd.DataFrame:
    """Every row of a campaign's results, ordered by run: ``run``, ``replication``, ``seed``, the
    axes, ``bounded``, ``diverged_at``, ``error``, then the metrics by name.

    Only the parts that verify are read (:meth:`ResultStore.verify`), with DuckDB, their columns
    united by name (runs of different controller kinds have different metrics); a metric a run
    does not have is null.
    """
    import duckdb

    from .plan import plan_from_manifest

    plan = plan_from_manifest(read_manifest(out))
    parts, _ = ResultStore(out).verify(plan)
    leading = [*RUN_COLUMNS, *plan.axis_keys, *STATUS_COLUMNS]
    if not parts:
        import pandas as pd

        return pd.DataFrame(columns=leading)
    files = [str(path) for _, path in sorted(parts.items())]
    with duckdb.connect() as con:
        frame = con.execute("SELECT * FROM read_parquet(?, union_by_name = true) ORDER BY run", [files]).df()
    metrics = sorted(c for c in frame.columns if c not in leading)
    return frame[leading + metrics]

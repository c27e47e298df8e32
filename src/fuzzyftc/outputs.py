"""Writing results to a folder, all or nothing.

Every command writes into a fresh temporary folder beside its target and, when everything is
written, swaps it into place with renames (Ctrl-C is held off for the two renames), so an
interrupted command leaves the previous complete output or none, never a mix. Nothing is ever
written through an existing path: the files are created in the new folder, so a symbolic link in
the old output cannot redirect a write. A target folder is only replaced if fuzzyftc wrote it (it
holds the marker file, or only names fuzzyftc writes); one with other files is refused.

Campaigns, tuning and studies write into their folder in place instead, over hours, and continue
it with ``--resume`` (:func:`prepare_in_place_folder`): the folder follows the same rules (never a
symbolic link, never a folder of foreign files), its marker names the command that owns it, so
that no other command writes into it and ``run`` or ``reproduce`` never replace it, and a process
that works in it holds its lock (:func:`folder_lock`).
"""

from __future__ import annotations

import contextlib
import json
import os
import re
import shutil
import signal
import tempfile
import threading
import uuid
from pathlib import Path

import numpy as np

from .metrics import to_json_ready
from .scenarios import ScenarioError, dump_scenario

FILES = ("trajectory.csv", "trajectory.parquet", "metrics.json", "figure.png", "scenario.toml")
MARKER = ".fuzzyftc-output"  # in every folder fuzzyftc writes: it may replace that folder later
_OURS = {*FILES, MARKER, "report.html", "summary.json", "kq_sensitivity.png"}
_REPLACEABLE_MARKER = "written by fuzzyftc; it may replace this folder\n"
#: the commands that work in their folder in place, and the names each writes there
IN_PLACE = {
    "campaign": {"manifest.json", "parts.jsonl", "results", "report.html", "figures"},
    "tune": {"tuning.db", "best.toml", "trials.csv", "pareto.csv"},
    "study": {"study.db", "report.html", "summary.json", "figures", "best", "trials", "test_runs.csv", "trials.csv"},
}
_IN_PLACE_MARKER = re.compile(r"^written by fuzzyftc (\w+); ")
LOCK = ".fuzzyftc-lock"
#: our hidden files (marker, locks), the temporary names of write_atomic and atomic_folder, and
#: the side files of the SQLite databases
_TRANSIENT = re.compile(r"^\.fuzzyftc-|^\..*(\.tmp|\.partial-\w+|\.old-\w+)$|^(tuning|study)\.db-(journal|wal|shm)$")


def _owner(folder: Path) -> str | None:
    """The in-place command whose marker ``folder`` holds (``campaign``, ``tune``, ``study``), or None."""
    marker = folder / MARKER
    if marker.is_symlink() or not marker.is_file():
        return None
    try:
        with open(marker, encoding="utf-8", errors="replace") as handle:
            match = _IN_PLACE_MARKER.match(handle.read(200))
    except OSError:
        return None
    return match.group(1) if match and match.group(1) in IN_PLACE else None


def _replaceable(folder: Path) -> bool:
    if _owner(folder) is not None:  # a campaign's, a tuning's or a study's results: never replaced
        return False
    if (folder / MARKER).is_file():
        return True
    for entry in folder.iterdir():
        if entry.name not in _OURS and not (entry.is_dir() and not entry.is_symlink() and _replaceable(entry)):
            return False
    return True


def check_output_folder(target: str | Path, option: str = "--out") -> Path:
    """Refuse, before any work, a target that cannot take the output (:class:`ScenarioError`).

    The target must not be a symbolic link or a file; if it exists it must be a folder fuzzyftc
    wrote; the nearest existing folder above it must let us create a folder in it (checked by
    creating and removing one).
    """
    target = Path(target)
    if target.is_symlink():
        raise ScenarioError(f"{option} {target}: is a symbolic link; give the folder itself")
    if target.exists():
        if not target.is_dir():
            raise ScenarioError(f"{option} {target}: exists and is not a folder")
        owner = _owner(target)
        if owner is not None:
            raise ScenarioError(
                f"{option} {target}: holds the results of fuzzyftc {owner}, which are never replaced; "
                "choose another folder"
            )
        if not _replaceable(target):
            raise ScenarioError(
                f"{option} {target}: exists and holds files fuzzyftc did not write (or results of a "
                "campaign, tuning or study inside it); choose another folder or empty this one"
            )
    _check_creatable(target, option)
    return target


def _check_creatable(target: Path, option: str) -> None:
    """Refuse a target whose nearest existing ancestor is not a folder we can create a folder in."""
    ancestor = target.absolute().parent
    while not ancestor.exists():
        ancestor = ancestor.parent
    if not ancestor.is_dir():
        raise ScenarioError(f"{option} {target}: {ancestor} is a file, not a folder")
    try:
        Path(tempfile.mkdtemp(prefix=".fuzzyftc-probe-", dir=ancestor)).rmdir()
    except OSError as exc:
        raise ScenarioError(
            f"{option} {target}: cannot create a folder in {ancestor} ({exc.strerror or exc})"
        ) from None


def prepare_in_place_folder(target: str | Path, command: str, option: str = "--out") -> Path:
    """Create ``target`` for ``command`` (``campaign``, ``tune`` or ``study``), or check that it is
    that command's folder, before any work (:class:`ScenarioError` otherwise).

    Refused: a symbolic link, a file, a folder another command owns (its marker says which), a
    folder with files fuzzyftc did not write. A folder without the marker is taken if it is
    empty or holds only names ``command`` writes (one written before the marker named its owner).
    The marker is written here; nothing is written through an existing symbolic link.
    """
    target = Path(target)
    names = IN_PLACE[command]
    if target.is_symlink():
        raise ScenarioError(f"{option} {target}: is a symbolic link; give the folder itself")
    if target.exists():
        if not target.is_dir():
            raise ScenarioError(f"{option} {target}: exists and is not a folder")
        if (target / MARKER).is_symlink():
            raise ScenarioError(f"{option} {target}: its {MARKER} is a symbolic link; choose another folder")
        owner = _owner(target)
        if owner is not None and owner != command:
            raise ScenarioError(
                f"{option} {target}: holds the results of fuzzyftc {owner}, not of fuzzyftc {command}; "
                "choose another folder"
            )
        if owner is None:
            foreign = sorted(e.name for e in target.iterdir() if e.name not in names and not _TRANSIENT.search(e.name))
            if foreign:
                shown = ", ".join(foreign[:3]) + (", ..." if len(foreign) > 3 else "")
                raise ScenarioError(
                    f"{option} {target}: exists and holds files fuzzyftc {command} does not write ({shown}); "
                    "choose another folder or empty this one"
                )
    else:
        _check_creatable(target, option)
    try:
        target.mkdir(parents=True, exist_ok=True)
        if _owner(target) != command:
            marker = f"written by fuzzyftc {command}; fuzzyftc adds to this folder (--resume) and never replaces it\n"
            tmp = target / f".{MARKER}.{os.getpid()}.tmp"
            tmp.write_text(marker, "utf-8")
            os.replace(tmp, target / MARKER)
    except OSError as exc:
        raise ScenarioError(f"{option} {target}: cannot be written ({exc.strerror or exc})") from None
    return target


@contextlib.contextmanager
def folder_lock(folder: str | Path, what: str = "works in", name: str = LOCK):
    """Hold an exclusive lock on ``folder`` (``fcntl.flock`` on its lock file ``name``) while the
    block runs; another process that asks for it gets a one-line :class:`ScenarioError` naming
    the process that holds it. The lock goes with the process: a killed process holds nothing."""
    import fcntl

    path = Path(folder) / name
    try:
        fd = os.open(path, os.O_RDWR | os.O_CREAT | os.O_NOFOLLOW | os.O_CLOEXEC, 0o644)
    except OSError as exc:
        raise ScenarioError(f"{folder}: cannot open its lock file {name} ({exc.strerror or exc})") from None
    try:
        try:
            fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
        except BlockingIOError:
            holder = os.pread(fd, 32, 0).decode("ascii", "replace").strip() or "unknown"
            raise ScenarioError(
                f"{folder}: another fuzzyftc process (pid {holder}) {what} this folder; wait for it to end, "
                "or stop it first"
            ) from None
        os.ftruncate(fd, 0)
        os.pwrite(fd, f"{os.getpid()}\n".encode(), 0)
        yield
    finally:
        os.close(fd)


@contextlib.contextmanager
def _holding_interrupts():
    """Hold SIGINT back (it is delivered afterwards) while the output is swapped into place."""
    if threading.current_thread() is not threading.main_thread() or not hasattr(signal, "pthread_sigmask"):
        yield
        return
    previous = signal.pthread_sigmask(signal.SIG_BLOCK, {signal.SIGINT})
    try:
        yield
    finally:
        signal.pthread_sigmask(signal.SIG_SETMASK, previous)


@contextlib.contextmanager
def atomic_folder(target: str | Path, option: str = "--out"):
    """Yield a fresh folder to write into; on success it becomes ``target`` (replacing a previous
    output whole), on any error or interrupt it is removed and ``target`` is left as it was."""
    target = check_output_folder(target, option)
    parent = target.absolute().parent
    try:
        parent.mkdir(parents=True, exist_ok=True)
        staging = Path(tempfile.mkdtemp(prefix=f".{target.name}.partial-", dir=parent))
    except OSError as exc:
        raise ScenarioError(f"{option} {target}: cannot be created ({exc.strerror or exc})") from None
    try:
        (staging / MARKER).write_text(_REPLACEABLE_MARKER)
        yield staging
        _sync(staging)
        with _holding_interrupts():
            if target.exists():
                retired = parent / f".{target.name}.old-{uuid.uuid4().hex[:8]}"
                os.rename(target, retired)
                os.rename(staging, target)
                shutil.rmtree(retired, ignore_errors=True)
            else:
                os.rename(staging, target)
    except BaseException:
        shutil.rmtree(staging, ignore_errors=True)
        raise


def _sync(folder: Path) -> None:
    """Flush the new files to disk before they replace the old ones."""
    for path in folder.rglob("*"):
        if path.is_file():
            with open(path, "rb") as handle:
                os.fsync(handle.fileno())


def write_run(result, out_dir: str | Path, trajectory: bool = True) -> Path:
    """Write ``result`` into the folder ``out_dir`` (a fresh one, see :func:`atomic_folder`).

    ``trajectory=False`` writes the metrics and the resolved scenario only (a metrics-only run
    has no trajectory to write).
    """
    from .plotting import plot_result

    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    (out / "metrics.json").write_text(json.dumps(to_json_ready(result.metrics()), indent=2) + "\n")
    (out / "scenario.toml").write_text(dump_scenario(result.scenario))
    if trajectory:
        write_trajectory(result.columns(), out)
        plot_result(result, path=out / "figure.png")
    return out


def write_trajectory(columns: dict[str, np.ndarray], out: Path) -> None:
    """``trajectory.csv`` (10 significant digits) and ``trajectory.parquet`` (every bit) of the
    float columns of :meth:`~fuzzyftc.simulation.result.SimulationResult.columns`.

    Written with NumPy and pyarrow, without pandas, whose import cost about a sixth of each
    ``fuzzyftc run`` (docs/performance.md, start-up): pyarrow builds each column from the array's
    memory (``Array.from_buffers``), as ``pyarrow.array`` would only after importing pandas to
    check whether the array is one of its types."""
    import pyarrow as pa
    import pyarrow.parquet as pq

    names = list(columns)
    arrays = [np.ascontiguousarray(columns[name], dtype=np.float64) for name in names]
    np.savetxt(
        out / "trajectory.csv", np.column_stack(arrays), fmt="%.10g", delimiter=",", header=",".join(names), comments=""
    )
    table = pa.Table.from_arrays(
        [pa.Array.from_buffers(pa.float64(), a.size, [None, pa.py_buffer(a)]) for a in arrays], names=names
    )
    pq.write_table(table, out / "trajectory.parquet")

"""Keeping the compiled loop's disk cache in step with every file it inlines.

Numba invalidates a cached function when its own source file changes, not when a function it
inlines from another file does (documented: "changes in other files are not detected"). The loop
inlines the controllers, the fuzzy basis, the faults, the references and the metrics, so an edit
to any of them would otherwise keep running the old machine code. Before the loop is first used
in a process, :func:`refresh` hashes the sources of those modules and, if they changed since the
cache was written, removes the loop's cache files so that Numba compiles afresh.
"""

from __future__ import annotations

import hashlib
from pathlib import Path

from ..numba_internals import cache_files, cache_folder

PACKAGE = Path(__file__).resolve().parents[1]
#: what the loop compiles in: every module the kernel, a controller's law or a plant reaches
INLINED = (
    "simulation",
    "controllers",
    "fuzzy",
    "faults",
    "filters",
    "plants",
    "metrics.py",
    "references.py",
    "config_types.py",
    "limits.py",
)
_checked: set = set()


def sources_digest() -> str:
    """SHA-256 over the Python sources of the modules the loop inlines (names and contents)."""
    digest = hashlib.sha256()
    paths = [
        p for name in INLINED for p in ([PACKAGE / name] if name.endswith(".py") else (PACKAGE / name).rglob("*.py"))
    ]
    for path in sorted(paths):
        digest.update(str(path.relative_to(PACKAGE)).encode())
        digest.update(path.read_bytes())
    return digest.hexdigest()


def refresh(dispatcher) -> None:
    """Drop ``dispatcher``'s cache files if the sources changed since they were written."""
    key = id(dispatcher)
    if key in _checked:
        return
    _checked.add(key)
    try:
        folder = cache_folder(dispatcher)
        stamp = folder / f"{dispatcher.py_func.__name__}.sources"
        digest = sources_digest()
        if stamp.is_file() and stamp.read_text().strip() == digest:
            return
        for path in cache_files(dispatcher):
            path.unlink(missing_ok=True)
        folder.mkdir(parents=True, exist_ok=True)
        stamp.write_text(digest + "\n")
    except OSError:
        pass  # a read-only install: Numba then caches elsewhere or not at all, never stale

"""Keeping the compiled loop's disk cache in step with every file it inlines.

Numba invalidates a cached function when its own source file changes, not when a function it
inlines from another file does (documented: "changes in other files are not detected"). The loop
inlines the controllers, the fuzzy basis, the faults, the references and the metrics, so an edit
to any of them would otherwise keep running the old machine code. Before the loop is first used
in a process, :func:`refresh` hashes the package's sources and, if they changed since the cache
was written, removes the loop's cache files so that Numba compiles afresh.
"""

from __future__ import annotations

import hashlib
from pathlib import Path

from .numba_internals import cache_files, cache_folder

PACKAGE = Path(__file__).resolve().parents[1]
_checked: set = set()


def sources_digest() -> str:
    """SHA-256 over the package's Python sources (names and contents)."""
    digest = hashlib.sha256()
    for path in sorted(PACKAGE.rglob("*.py")):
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

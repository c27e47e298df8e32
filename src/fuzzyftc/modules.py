"""Importing a user's module that registers plants or controllers (``--module``, campaigns).

A ``.py`` file is loaded under a private name derived from its path, so that a file called
``json.py`` does not replace the standard module and two files of the same name do not replace
each other; a dotted name is imported as usual. Each is imported once per process.
"""

from __future__ import annotations

import hashlib
import importlib
import importlib.util
import sys
from pathlib import Path
from types import ModuleType

_loaded: dict[str, ModuleType] = {}


def private_name(path: Path) -> str:
    """The module name a file is loaded under: ``fuzzyftc_user_module_<stem>_<hash of its path>``."""
    digest = hashlib.sha256(str(path.resolve()).encode()).hexdigest()[:12]
    return f"fuzzyftc_user_module_{path.stem if path.stem.isidentifier() else 'file'}_{digest}"


def module_file(spec: str) -> Path | None:
    """The file ``spec`` is loaded from, found without running it: a ``.py`` file itself, or the
    source the import system finds for a dotted name (whose parent packages it imports); None for
    a module without a source file."""
    if spec.endswith(".py"):
        return Path(spec)
    try:
        found = importlib.util.find_spec(spec)
    except (ImportError, ValueError):
        return None
    if found is None or not found.has_location or not found.origin:
        return None
    return Path(found.origin)


def module_record(spec: str) -> dict[str, str | None]:
    """What identifies a module's code: its name (a file's name without its folder, so that the
    same file elsewhere is the same module) and the SHA-256 of its source (None if it has none).

    Raises ``FileNotFoundError`` for a ``.py`` file that is not there."""
    path = module_file(spec)
    digest = None
    if path is not None:
        with open(path, "rb") as handle:
            digest = hashlib.file_digest(handle, "sha256").hexdigest()
    return {"module": Path(spec).name if spec.endswith(".py") else spec, "sha256": digest}


def import_user_module(spec: str) -> ModuleType:
    """Import ``spec``, a ``.py`` file or a dotted module name; raises what the module raises
    (``FileNotFoundError`` for a file that is not there)."""
    if spec in _loaded:
        return _loaded[spec]
    if spec.endswith(".py"):
        path = Path(spec)
        if not path.is_file():
            raise FileNotFoundError(f"no such file: {spec}")
        name = private_name(path)
        module_spec = importlib.util.spec_from_file_location(name, path)
        if module_spec is None or module_spec.loader is None:
            raise ImportError(f"{spec}: not a Python module that can be loaded")
        module = importlib.util.module_from_spec(module_spec)
        sys.modules[name] = module
        try:
            module_spec.loader.exec_module(module)
        except BaseException:
            sys.modules.pop(name, None)
            raise
    else:
        module = importlib.import_module(spec)
    _loaded[spec] = module
    return module

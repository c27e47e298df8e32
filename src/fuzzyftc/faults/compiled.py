"""Fault expressions compiled to machine code, one function per expression structure.

The loop evaluates every actuator fault's ``rho`` and ``ubar`` (Table 1, eq. 3) at each stage of
each step through a function of :data:`EXPRESSION_SIGNATURE`::

    value = evaluate(p, variables, args, ops, bounds, stack)   # program p of a ProgramTable

Two functions have that signature:

- :func:`interpreter`: runs program ``p``'s op codes on a small stack
  (:func:`~fuzzyftc.faults.expressions.evaluate_program`); one compiled function for every
  expression there is. The loop itself inlines the same interpreter and calls it directly when
  the expressions are not compiled (called through a function pointer it cost 8 % of a run);
- :func:`compiled_function` of a table: the table's programs written out as straight-line code,
  one assignment per op code, compiled by Numba. Each operation is a call of the interpreter's
  own :func:`~fuzzyftc.faults.expressions.apply_binary` or
  :func:`~fuzzyftc.faults.expressions.apply_unary` with a constant code, which LLVM folds to the
  one operation, so the two give the same bits (``tests/test_compiled_expressions.py``).

The generated code depends on the programs' *structure* only (their op codes and the variables
they read): every number is read from ``args`` at run time, so the runs of a campaign that differ
in a fault's magnitude or start share one function. A structure is compiled once per process and
kept on disk (the generated module in :func:`cache_folder`, its machine code in Numba's cache), so
a later process loads it. No text of the scenario reaches the generated source: it is made of
op codes and indices only.

Which one a run uses is the ``expressions`` option of :func:`~fuzzyftc.simulate` and
:func:`~fuzzyftc.simulate_batch` (:func:`evaluator_for`): ``"interpreted"``, ``"compiled"``, or
``"auto"`` (default): compiled if this process or an earlier one compiled the structure (loading
it from the disk cache takes about 2 ms); otherwise interpreted, and a batch compiles it once the
process has run it :data:`AUTO_AFTER` times, where compiling (about a second) pays for itself. A
single :func:`~fuzzyftc.simulate` never waits for the compiler.
"""

from __future__ import annotations

import hashlib
import importlib.util
import os
import sys
import threading
import warnings
from pathlib import Path
from typing import Literal

import numba
import numpy as np
from numba import types

from .expressions import BINARY_BASE, CONST, NEG, UNARY_BASE, VAR, Programs, evaluate_program

#: ``value = f(p, variables, args, ops, bounds, stack)``: program ``p`` of a
#: :class:`~fuzzyftc.faults.expressions.Programs` table at ``variables = [t, x, u]``
EXPRESSION_SIGNATURE = types.float64(
    types.int64,
    types.float64[::1],
    types.float64[::1],
    types.int64[::1],
    types.int64[::1],
    types.float64[::1],
)
#: how the loop evaluates fault expressions (see the module docstring)
ExpressionMode = Literal["auto", "compiled", "interpreted"]
EXPRESSION_MODES = ("auto", "compiled", "interpreted")
#: ``"auto"`` compiles a structure once it has been run this many times in the process
AUTO_AFTER = 16
#: the generated modules' package-like prefix in ``sys.modules``
_MODULE_PREFIX = "_fuzzyftc_expressions_"

_lock = threading.RLock()  # compiled_function falls back to interpreter() while holding it
_interpreter = None
_compiled: dict[str, object] = {}
_uses: dict[str, int] = {}


def _interpret(p, variables, args, ops, bounds, stack):
    return evaluate_program(ops, args, bounds[p], bounds[p + 1], variables, stack)


def interpreter():
    """The interpreter as a function of :data:`EXPRESSION_SIGNATURE` (compiled on first use)."""
    global _interpreter
    if _interpreter is None:
        with _lock:
            if _interpreter is None:
                _interpreter = numba.cfunc(EXPRESSION_SIGNATURE, cache=True, error_model="numpy")(_interpret)
    return _interpreter


def structure_key(programs: Programs) -> str:
    """SHA-256 of what the generated code depends on: op codes, program bounds and the index of
    every variable read (not the constants, which the code reads from ``args``)."""
    ops = np.ascontiguousarray(programs.ops, dtype=np.int64)
    reads = np.where(ops == VAR, np.asarray(programs.args), -1.0)
    digest = hashlib.sha256()
    for array in (ops, np.ascontiguousarray(programs.bounds, dtype=np.int64), np.ascontiguousarray(reads)):
        digest.update(array.tobytes())
        digest.update(b"|")
    return digest.hexdigest()


def generated_source(programs: Programs) -> str:
    """Python source of ``evaluate(p, v, a, ops, bounds, stack)`` for the table ``programs``.

    Program ``p`` becomes a branch of straight-line assignments, one per op code, in the order the
    interpreter runs them: ``CONST`` reads its number from ``a``, ``VAR`` its variable from ``v``,
    every other op calls ``apply_binary`` or ``apply_unary`` with its code, or negates."""
    ops = np.asarray(programs.ops, dtype=np.int64)
    args = np.asarray(programs.args, dtype=np.float64)
    bounds = np.asarray(programs.bounds, dtype=np.int64)
    lines = [
        f"# generated by fuzzyftc.faults.compiled, structure {structure_key(programs)}",
        "from fuzzyftc.faults.expressions import apply_binary, apply_unary",
        "",
        "",
        "def evaluate(p, v, a, ops, bounds, stack):",
    ]
    for p in range(bounds.size - 1):
        lines.append(f"    if p == {p}:")
        stack: list[str] = []
        for g in range(int(bounds[p]), int(bounds[p + 1])):
            op, name = int(ops[g]), f"r{g}"
            if op == CONST:
                value = f"a[{g}]"
            elif op == VAR:
                value = f"v[{int(args[g])}]"
            elif op == NEG:
                value = f"-{stack.pop()}"
            elif op < UNARY_BASE or op >= BINARY_BASE:
                right, left = stack.pop(), stack.pop()
                value = f"apply_binary({op}, {left}, {right})"
            else:
                value = f"apply_unary({op - UNARY_BASE}, {stack.pop()})"
            lines.append(f"        {name} = {value}")
            stack.append(name)
        lines.append(f"        return {stack[-1]}")
    lines.append("    return 0.0")
    return "\n".join(lines) + "\n"


def cache_folder() -> Path:
    """Where generated modules are kept: ``$FUZZYFTC_CACHE_DIR/expressions``, else the user's
    cache folder (``$XDG_CACHE_HOME`` or ``~/.cache``) ``/fuzzyftc/expressions``."""
    root = os.environ.get("FUZZYFTC_CACHE_DIR")
    if not root:
        root = str(Path(os.environ.get("XDG_CACHE_HOME") or Path.home() / ".cache") / "fuzzyftc")
    return Path(root) / "expressions"


def _module_path(key: str) -> Path:
    return cache_folder() / f"structure_{key[:32]}.py"


def _load_module(key: str, source: str):
    """The generated module of ``key``, written into :func:`cache_folder` if it is not there."""
    path = _module_path(key)
    if not (path.is_file() and path.read_text() == source):
        path.parent.mkdir(parents=True, exist_ok=True)
        staging = path.with_suffix(f".{os.getpid()}.{threading.get_ident()}.tmp")
        staging.write_text(source)
        staging.replace(path)  # atomic: a concurrent process reads the old file or the new one
    name = _MODULE_PREFIX + key[:32]
    spec = importlib.util.spec_from_file_location(name, path)
    assert spec is not None and spec.loader is not None
    module = importlib.util.module_from_spec(spec)
    sys.modules[name] = module
    spec.loader.exec_module(module)
    return module


def compiled_function(programs: Programs):
    """The table's programs compiled to one function of :data:`EXPRESSION_SIGNATURE`, from this
    process's memory, the disk cache, or compiled now (about a second); the interpreter if no
    cache folder can be written (with a warning)."""
    key = structure_key(programs)
    function = _compiled.get(key)
    if function is not None:
        return function
    with _lock:
        if key not in _compiled:
            source = generated_source(programs)
            try:
                module = _load_module(key, source)
            except OSError as exc:  # no writable cache folder: the interpreter, which gives the same bits
                warnings.warn(f"fault expressions not compiled: cannot write {cache_folder()} ({exc})", stacklevel=2)
                return interpreter()
            function = numba.cfunc(EXPRESSION_SIGNATURE, cache=True, error_model="numpy")(module.evaluate)
            _compiled[key] = function
        return _compiled[key]


def evaluator_for(programs: Programs, mode: str = "auto", key: str | None = None) -> tuple:
    """``(function, compiled)`` for the loop: the programs' compiled function and True, or, when
    they are to be interpreted, :func:`interpreter` and False (the loop then runs its own inlined
    interpreter and never calls the function).

    ``mode`` is one of :data:`EXPRESSION_MODES`, or ``"available"``: compiled if this process or
    an earlier one compiled the structure, never compiling now (what a single ``simulate`` does
    with ``"auto"``, so that one run, or an explorer's drag, never waits for the compiler)."""
    if mode not in (*EXPRESSION_MODES, "available"):
        raise ValueError(f"expressions = {mode!r}: allowed: {', '.join(map(repr, EXPRESSION_MODES))}")
    function = None
    if mode == "compiled" and len(programs.bounds) > 1:
        function = compiled_function(programs)
    elif mode in ("auto", "available") and len(programs.bounds) > 1:
        key = key or structure_key(programs)
        function = _compiled.get(key)
        if function is None:
            ready = False
            if mode == "auto":
                with _lock:
                    _uses[key] = _uses.get(key, 0) + 1
                    ready = _uses[key] > AUTO_AFTER
            # compiled by an earlier process: its machine code loads from the disk cache in ms
            function = compiled_function(programs) if ready or _module_path(key).is_file() else None
    if function is None or function is interpreter():
        return interpreter(), False
    return function, True

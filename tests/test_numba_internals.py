"""What fuzzyftc.simulation.numba_internals relies on in Numba, checked so that an upgrade that
changes it fails here, loudly, instead of slowing or corrupting the loop.

- an unmanaged view is the same memory (reads and writes go through), for arrays and for arrays
  inside nested named tuples;
- it carries no reference count: a loop over views compiles to code with no atomic
  read-modify-write, while the same loop over managed arrays has them (so the check can fail);
- the kernel's cache files are where cache_files() says, and cache.refresh() drops them when the
  sources' digest changes.
"""

from typing import NamedTuple

import numba
import numpy as np
import pytest

import fuzzyftc
from fuzzyftc.controllers.daffttc import Daffttc
from fuzzyftc.simulation import cache
from fuzzyftc.simulation.kernel import kernel_for
from fuzzyftc.simulation.numba_internals import cache_files, cache_folder, unmanaged


class Inner(NamedTuple):
    values: np.ndarray
    scale: float


class Outer(NamedTuple):
    inner: Inner
    matrix: np.ndarray
    flag: bool


@numba.njit
def _write_through(structure):
    view = unmanaged(structure)
    view.inner.values[1] = 7.0
    view.matrix[1, 0] = view.inner.values[0] * view.inner.scale
    return view.matrix[1, 0] + (1.0 if view.flag else 0.0)


def test_views_are_the_same_memory():
    structure = Outer(Inner(np.array([2.0, 0.0]), 3.0), np.zeros((2, 2)), True)
    assert _write_through(structure) == 7.0
    assert structure.inner.values[1] == 7.0 and structure.matrix[1, 0] == 6.0


def _loop_ir(use_views: bool) -> str:
    def helper(a, i):
        return a[i] * 2.0

    inlined = numba.njit(inline="always")(helper)

    def body(structure, n):
        if use_views:
            structure = unmanaged(structure)
        total = 0.0
        for i in range(n):
            # a slice made in the loop, as the kernel makes them (a stage's row of a buffer):
            # an atomic increment of its reference count when the array is managed
            inner = structure.inner if i % 3 else Inner(structure.matrix[0], 1.0)
            if total > 5:
                total -= inlined(inner.values, i % 2)
            else:
                total += inlined(inner.values, i % 2)
        return total

    function = numba.njit(body)
    structure = Outer(Inner(np.array([1.0, 2.0]), 1.0), np.zeros((1, 2)), False)
    function(structure, 10)
    return function.inspect_llvm(function.signatures[0])


def test_views_carry_no_reference_count():
    managed, views = _loop_ir(False), _loop_ir(True)
    assert "atomicrmw" in managed  # reference counting is there without the views ...
    assert "atomicrmw" not in views  # ... and gone with them


def test_cache_files_and_refresh(tmp_path, monkeypatch):
    fuzzyftc.simulate(fuzzyftc.load_scenario("paper-case1", {"sim.T": 0.1}))
    kernel = kernel_for(Daffttc)
    files = cache_files(kernel)
    assert any(p.suffix == ".nbi" for p in files) and any(p.suffix == ".nbc" for p in files)
    assert all(p.parent == cache_folder(kernel) and p.is_file() for p in files)
    stamp = cache_folder(kernel) / "closed_loop.sources"
    assert stamp.read_text().strip() == cache.sources_digest()

    # a copy of the cache files, to show that refresh() removes them on a digest change
    copies = []
    for p in files:
        target = tmp_path / p.name
        target.write_bytes(p.read_bytes())
        copies.append(target)

    class Fake:
        py_func = kernel.py_func

    monkeypatch.setattr(cache, "cache_folder", lambda d: tmp_path)
    monkeypatch.setattr(cache, "cache_files", lambda d: copies)
    (tmp_path / "closed_loop.sources").write_text("an older digest\n")
    cache.refresh(Fake())
    assert not any(p.exists() for p in copies)
    assert (tmp_path / "closed_loop.sources").read_text().strip() == cache.sources_digest()


def test_unmanaged_refuses_what_it_cannot_view():
    @numba.njit
    def scalar(x):
        return unmanaged(x)

    with pytest.raises(numba.core.errors.TypingError):
        scalar(1.0)

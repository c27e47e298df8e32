"""What fuzzyftc.numba_internals relies on in Numba, checked so that an upgrade that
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
from fuzzyftc.numba_internals import cache_files, cache_folder, unmanaged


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


# --- the arithmetic intrinsics and the per-run views of the lanes ------------------------------

def test_fused_multiply_add_rounds_once():
    """``fused_multiply_add(a, b, c)`` is ``a * b + c`` computed exactly and rounded once: checked
    against exact rational arithmetic, on cases where rounding the product first differs."""
    from fractions import Fraction

    from fuzzyftc.numba_internals import fused_multiply_add

    @numba.njit
    def fma_all(a, b, c, out):
        for r in range(a.shape[0]):
            out[r] = fused_multiply_add(a[r], b[r], c[r])

    rng = np.random.default_rng(3)
    a, b = rng.normal(size=2000), rng.normal(size=2000)
    c = -(a * b) + rng.normal(size=2000) * 1e-17  # cancellation: the exact product matters
    out = np.empty_like(a)
    fma_all(a, b, c, out)
    exact = np.array([float(Fraction(x) * Fraction(y) + Fraction(z)) for x, y, z in zip(a, b, c)])
    assert np.array_equal(out, exact)
    assert np.count_nonzero(out != a * b + c) > 1000  # two roundings give other numbers


def test_float_from_bits_and_lane_view():
    from fuzzyftc.numba_internals import float_from_bits, lane_view

    @numba.njit
    def from_bits(bits):
        return float_from_bits(bits)

    for value in (1.0, -2.5, 2.0**-1074, np.inf):
        assert from_bits(np.array(value).view(np.int64).item()) == value

    # three runs stacked, the run first: a scalar field becomes a 1-D array, an array gains an axis
    stacked = Outer(inner=Inner(values=np.arange(12.0).reshape(3, 4), scale=np.array([0.5, 1.5, 2.5])),
                    matrix=np.arange(24.0).reshape(3, 2, 4), flag=np.array([True, False, True]))

    @numba.njit
    def read(structure, lane):
        view = lane_view(structure, lane)  # the structure of one run, same named tuple types
        view.inner.values[1] = -1.0  # writes go through to the stacked arrays
        return view.inner.values.sum(), view.inner.scale, view.flag, view.matrix[1, 2], view.matrix.shape[1]

    for lane in range(3):
        total, scale, flag, entry, width = read(stacked, lane)
        assert stacked.inner.values[lane, 1] == -1.0
        assert total == stacked.inner.values[lane].sum() and scale == stacked.inner.scale[lane]
        assert flag == stacked.flag[lane] and entry == stacked.matrix[lane, 1, 2] and width == 4

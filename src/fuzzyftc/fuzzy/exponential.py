"""The exponential of the Gaussian memberships (Section 4), in arithmetic alone, so that it vectorises.

``math.exp`` is a call into the C library, which LLVM cannot vectorise (Numba vectorises it only
through Intel's SVML, which the llvmlite wheels are built without); the memberships need 20 of
them per RK4 stage in the paper's configuration, and a batch of runs in the vector lanes needs
them for every run at once. :func:`exp_nonpositive` is the textbook method (Cody and Waite,
*Software Manual for the Elementary Functions*, 1980; Muller, *Elementary Functions*, 2016,
ch. 11):

1. reduce: ``x = k ln 2 + r`` with ``k = round(x / ln 2)`` and ``|r| <= ln 2 / 2``, ``ln 2`` split
   into a head with trailing zeros and a tail (fdlibm's ``ln2HI``, ``ln2LO``), each product
   subtracted with one rounding (a fused multiply-add);
2. approximate ``exp(r)`` by its Taylor polynomial of degree 13 (the truncation error
   ``(ln 2 / 2)^14 / 14! < 4e-18`` is below a fiftieth of an ulp), evaluated by Horner's rule in
   fused multiply-adds;
3. scale by ``2^k`` as ``2^(k1) 2^(k2)``, ``k1 + k2 = k``, both powers normal numbers built from their
   bits: the first product is exact, the second rounds once, also into the subnormal range.

The memberships' shifted exponents are in ``[-745, 0]`` (below, the result is 0 as
``math.exp``'s); ``tests/test_fuzzy_basis.py`` measures the error against ``math.exp`` over that
range: at most 1 ulp (docs/performance.md gives the measured maximum). ``exp(0) = 1`` exactly,
so the dominant set of every input keeps its exact weight. The same function serves a single
run and a batch of runs in the lanes, which is why a batch entry is bit-identical to the run
alone.
"""

from __future__ import annotations

import math

import numba

from ..numba_internals import float_from_bits, fused_multiply_add

#: below this the exponential rounds to 0 (exp(-745.2) < 2^-1075, half the least subnormal)
UNDERFLOW = -746.0
LOG2_E = 1.4426950408889634
LN2_HEAD = 6.93147180369123816490e-01  # fdlibm ln2HI: 32 significant bits, k * LN2_HEAD is exact
LN2_TAIL = 1.90821492927058770002e-10  # fdlibm ln2LO: ln 2 - LN2_HEAD
ROUNDING_SHIFT = 6755399441055744.0  # 1.5 * 2^52: adding it rounds to an integer
TAYLOR = tuple(1.0 / math.factorial(j) for j in range(14))  # 1/j!, j = 0..13
C0, C1, C2, C3, C4, C5, C6, C7, C8, C9, C10, C11, C12, C13 = TAYLOR
EXPONENT_BIAS = 1023
MANTISSA_BITS = 52


@numba.njit(cache=True, inline="always")
def exp_nonpositive(x):
    """``exp(x)`` for ``x <= 0`` (and NaN), within 1 ulp of ``math.exp``, in arithmetic only.

    Arguments below ``UNDERFLOW`` give 0; NaN gives NaN. Branch-free but for the final choice,
    so that a loop of calls vectorises.
    """
    inside = x >= UNDERFLOW
    xs = x if inside else 0.0
    k = fused_multiply_add(xs, LOG2_E, ROUNDING_SHIFT) - ROUNDING_SHIFT  # round(x / ln 2)
    r = fused_multiply_add(-k, LN2_HEAD, xs)
    r = fused_multiply_add(-k, LN2_TAIL, r)
    p = fused_multiply_add(C13, r, C12)
    p = fused_multiply_add(p, r, C11)
    p = fused_multiply_add(p, r, C10)
    p = fused_multiply_add(p, r, C9)
    p = fused_multiply_add(p, r, C8)
    p = fused_multiply_add(p, r, C7)
    p = fused_multiply_add(p, r, C6)
    p = fused_multiply_add(p, r, C5)
    p = fused_multiply_add(p, r, C4)
    p = fused_multiply_add(p, r, C3)
    p = fused_multiply_add(p, r, C2)
    p = fused_multiply_add(p, r, C1)
    p = fused_multiply_add(p, r, C0)
    exponent = numba.int64(k)
    half = exponent >> 1  # k1 = floor(k / 2), k2 = k - k1: both >= -539, so 2^k1, 2^k2 are normal
    scaled = p * float_from_bits((half + EXPONENT_BIAS) << MANTISSA_BITS)
    scaled = scaled * float_from_bits((exponent - half + EXPONENT_BIAS) << MANTISSA_BITS)
    if inside:
        return scaled
    return 0.0 if x < 0.0 else x  # NaN stays NaN

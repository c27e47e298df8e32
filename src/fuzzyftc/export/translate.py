"""From the restricted Python the compiled laws are written in to C99, driven by their own source.

The controllers' laws (``output``, ``advance`` and the Numba helpers they call) are plain Python
that Numba compiles; this module reads the same functions with :mod:`inspect` and :mod:`ast` and
writes them as C, so that the C and the simulated law have one definition. What it accepts is
what the laws use:

- ``for`` over ``range`` (constant step), ``while``, ``if``/``elif``/``else``, ``break``,
  ``continue``, ``return``, ``pass``;
- scalar locals (``float``, ``int``, ``bool``), tuple assignment ``a, b = x, y``, augmented
  assignment;
- arithmetic, comparisons (chained too), ``and``/``or``/``not``, ``x if c else y``, ``abs``,
  ``min``, ``max``, ``float``, ``int``, ``len``, ``math.*`` functions and constants, ``numba``
  integer casts;
- arrays of the data tuples and the step's arguments: element reads and writes, row views
  (``theta = ap.theta[i]``), ``.shape``;
- calls of other compiled helpers and of a plant's dynamics, translated in turn, one C function
  per combination of constant arguments and array shapes (Numba's own specialisation).

Anything else is refused with a :class:`TranslationError` naming the function, the file and line
and the construct; nothing is guessed.

Values known when the scenario is exported are folded into the code: integer and boolean fields
of the data tuples (the choice of robust term, of leakage, whether the basis is shared), the
arrays' shapes, constant arguments (the sampled step always calls the law at stage 0, node 0),
module constants. Floating-point fields and arrays stay data: a field that the C code writes is a
member of the state struct, every other one a member of the parameter struct. Arrays are flat C
arrays indexed in row-major order; views are pointers into them.

Folding changes no result: only exact operations are folded (integer arithmetic, comparisons,
and ``+ - * /`` of doubles, which Python rounds exactly as C does), never a ``math`` function.
"""

from __future__ import annotations

import ast
import builtins
import dataclasses
import inspect
import math
import re
import textwrap
import types as pytypes
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, NoReturn, cast

import numpy as np

# -- errors ------------------------------------------------------------------------------------


class TranslationError(Exception):
    """A construct the translator cannot write as C (the message is one line)."""


# -- types and values ---------------------------------------------------------------------------

FLOAT, INT, BOOL = "float", "int", "bool"  # Python float, int, bool
C_SCALAR = {FLOAT: "double", INT: "long", BOOL: "int"}
SCALARS = (FLOAT, INT, BOOL)

# C operator precedence (higher binds tighter)
PRIMARY, UNARY, MUL, ADD, REL, EQ, AND, OR, COND = 16, 15, 13, 12, 10, 9, 5, 4, 3

NO_VALUE = object()
PACKAGE = Path(__file__).resolve().parents[1]  # the fuzzyftc package folder

# Numba's integers are int64, and its arithmetic on them wraps; C's signed overflow is undefined.
# The translator bounds every integer (an interval), writes plain C where the result provably
# fits and a wrapping helper where it may not (docs/export_c.md, "Integers").
INT64_MIN, INT64_MAX = -(2**63), 2**63 - 1
FULL = (INT64_MIN, INT64_MAX)  # nothing known
EMPTY = (1, 0)  # no value at all: code that never runs for the exported data
INT32_MAX = 2**31 - 1  # what any C long holds


@dataclass(frozen=True)
class ArrayType:
    """A fixed-size array: element type, shape and where its elements live (``root``)."""

    dtype: str
    shape: tuple
    root: tuple = ()  # ("field", path...) | ("param", k) | ("local", name) | ("table", name)

    @property
    def size(self) -> int:
        return int(np.prod(self.shape, dtype=np.int64))

    def strides(self) -> list[int]:
        out, acc = [], 1
        for n in reversed(self.shape):
            out.append(acc)
            acc *= n
        return out[::-1]


@dataclass(frozen=True)
class StructRef:
    """A named tuple of the step's data, at ``path`` from the root (resolved at translation)."""

    path: tuple
    value: Any = field(compare=False, hash=False)


@dataclass(frozen=True)
class FunctionRef:
    """A Python function that is translated when called."""

    function: Any
    label: str


@dataclass(frozen=True)
class Module:
    name: str  # "math" | "numba"


@dataclass(frozen=True)
class Builtin:
    name: str


@dataclass(frozen=True)
class TupleType:
    """A tuple of numbers known at translation time (a module constant such as RK4_NODES)."""

    name: str


@dataclass(frozen=True)
class Val:
    """A translated expression: C code, type, precedence, and what is known about it."""

    code: str = ""
    type: Any = None
    prec: int = PRIMARY
    const: Any = NO_VALUE  # the value, when known at translation time
    names: frozenset = frozenset()  # C identifiers (locals, parameters, P, S) the code reads
    pure: bool = True  # no side effects
    nonneg: bool = False  # an integer known to be >= 0
    offset: Any = None  # arrays: the element offset (a Val) from ``code``, the base pointer
    elements: tuple = ()  # a runtime tuple literal: its element Vals
    bounds: Any = None  # integers: (lo, hi) that the value provably lies in (None: any int64)
    facts: tuple = ()  # conditions: (C local, lo, hi) that hold for a local where the condition is true
    source_constant: bool = False  # a constant written in the source (CPython folds arithmetic on these)

    @property
    def is_const(self) -> bool:
        return self.const is not NO_VALUE


def literal(value) -> Val:
    """A constant: Python bool, int or float (NumPy scalars too)."""
    if isinstance(value, (bool, np.bool_)):
        return Val("1" if value else "0", BOOL, const=bool(value), nonneg=True)
    if isinstance(value, (int, np.integer)):
        v = int(value)
        if not INT64_MIN <= v <= INT64_MAX:
            raise TranslationError(f"the integer {v} is outside Numba's int64")
        return Val(int_literal(v), INT, PRIMARY if v >= 0 or v == INT64_MIN else UNARY, const=v, nonneg=v >= 0)
    if isinstance(value, (float, np.floating)):
        x = float(value)
        return Val(
            float_literal(x), FLOAT, UNARY if (x < 0 or (x == 0 and math.copysign(1, x) < 0)) else PRIMARY, const=x
        )
    raise TypeError(value)


def int_literal(v: int) -> str:
    """An int64 as C: ``-9223372036854775808`` would be the negation of a constant too large for
    any signed type, so the smallest is written as a difference."""
    return "(-9223372036854775807 - 1)" if v == INT64_MIN else str(v)


def wrap_int64(v: int) -> int:
    """``v`` as Numba's int64 arithmetic leaves it (two's complement, modulo 2**64)."""
    return (v - INT64_MIN) % 2**64 + INT64_MIN


def float_to_int64(x: float) -> int:
    """``int(x)`` as the compiled kernel computes it on x86-64: truncation, and ``INT64_MIN`` for
    NaN and for values outside int64 (the instruction's "integer indefinite")."""
    if math.isfinite(x) and -(2.0**63) <= x < 2.0**63:
        return int(x)
    return INT64_MIN


# -- integer intervals ----------------------------------------------------------------------------


def is_empty(b) -> bool:
    return b[0] > b[1]


def hull(a, b):
    """The smallest interval holding both."""
    if is_empty(a):
        return b
    if is_empty(b):
        return a
    return (min(a[0], b[0]), max(a[1], b[1]))


def intersect(a, b):
    return (max(a[0], b[0]), min(a[1], b[1]))


def fits_int64(b) -> bool:
    return is_empty(b) or (INT64_MIN <= b[0] and b[1] <= INT64_MAX)


def interval_arithmetic(op, a, b):
    """The exact interval of ``a op b`` (Python integers, no wrapping) for ``+ - * // %`` and
    ``min``/``max`` (``op`` an ast operator class or ``"min"``/``"max"``)."""
    if is_empty(a) or is_empty(b):
        return EMPTY
    if op is ast.Add:
        return (a[0] + b[0], a[1] + b[1])
    if op is ast.Sub:
        return (a[0] - b[1], a[1] - b[0])
    if op is ast.Mult:
        corners = [x * y for x in a for y in b]
        return (min(corners), max(corners))
    if op is ast.FloorDiv:  # b excludes 0: monotone in each argument, extremes at the corners
        corners = [x // y for x in a for y in b]
        return (min(corners), max(corners))
    if op is ast.Mod:  # Python's %: the sign of b
        return (0, b[1] - 1) if b[0] > 0 else (b[0] + 1, 0)
    if op == "min":
        return (min(a[0], b[0]), min(a[1], b[1]))
    if op == "max":
        return (max(a[0], b[0]), max(a[1], b[1]))
    raise ValueError(op)


def bounds_of(v: Val):
    """The interval an integer (or boolean) value provably lies in."""
    if v.is_const and isinstance(v.const, (bool, int)):
        return (int(v.const), int(v.const))
    if v.type == BOOL:
        return (0, 1)
    if v.bounds is not None:
        return v.bounds
    return (0, INT64_MAX) if v.nonneg else FULL


def needs_64_bit_long(code: str, helpers) -> bool:
    """Whether C code relies on a 64-bit ``long``: an integer constant beyond 32 bits, or a helper
    that computes Numba's int64 (a C ``long`` may have 32 bits, e.g. on a Cortex-M)."""
    if set(helpers) & WIDE_HELPERS:
        return True
    return any(int(d) > INT32_MAX for d in re.findall(r"(?<![\w.])(\d+)(?![\w.])", code))


def float_literal(v: float) -> str:
    """``repr`` round-trips every double exactly, and C reads it back to the same double."""
    if math.isnan(v):
        return "NAN"
    if math.isinf(v):
        return "INFINITY" if v > 0 else "-INFINITY"
    text = repr(v)
    return text if any(c in text for c in ".en") else text + ".0"


def paren(val: Val, needed: int) -> str:
    return val.code if val.prec >= needed else f"({val.code})"


def unify(a: str, b: str) -> str:
    """Numba's unification of two scalar types (int and float give float)."""
    if a == b:
        return a
    if FLOAT in (a, b):
        return FLOAT
    return INT


# -- statements ---------------------------------------------------------------------------------


@dataclass
class SetLocal:
    name: str
    value: Val
    op: str = "="  # "=" or a compound assignment "+=", "-=", "*=", "/="


@dataclass
class Store:
    target: str
    target_names: frozenset
    value: Val
    op: str = "="


@dataclass
class Effect:
    value: Val  # a call evaluated for its side effects


@dataclass
class If:
    cond: Val
    body: list
    orelse: list


@dataclass
class For:
    var: str
    start: Val
    stop: Val
    step: int
    body: list


@dataclass
class While:
    cond: Val
    body: list


@dataclass
class Return:
    value: Val | None


@dataclass
class Jump:
    kind: str  # "continue" | "break"


@dataclass
class LocalArray:
    """A tuple literal materialised as a local C array, ``name[k] = values[k]``."""

    name: str
    values: list


def terminates(stmts) -> bool:
    for s in stmts:
        if isinstance(s, Return):
            return True
        if isinstance(s, If) and s.orelse and terminates(s.body) and terminates(s.orelse):
            return True
    return False


# -- names --------------------------------------------------------------------------------------

C_KEYWORDS = set(
    """auto break case char const continue default do double else enum extern float for goto if
inline int long register restrict return short signed sizeof static struct switch typedef union unsigned void
volatile while _Bool _Complex _Imaginary""".split()
)
MATH_NAMES = set(
    """acos asin atan atan2 cos sin tan cosh sinh tanh acosh asinh atanh exp exp2 expm1 frexp ldexp log
log10 log1p log2 logb modf pow sqrt cbrt hypot ceil floor fabs fmod fmin fmax fdim fma erf erfc gamma lgamma tgamma
j0 j1 jn y0 y1 yn isnan isinf isfinite isnormal signbit copysign nan round lround trunc rint nearbyint remainder
remquo scalbn ilogb nextafter nexttoward INFINITY NAN HUGE_VAL fpclassify main""".split()
)
RESERVED = C_KEYWORDS | MATH_NAMES | {"P", "S"}


def c_name(name: str) -> str:
    """A Python identifier as a C identifier that cannot clash with a keyword or ``<math.h>``."""
    return name + "_" if name in RESERVED else name


def member_name(name: str) -> str:
    """A named tuple's field as a struct member: members have their own name space in C, so only
    keywords and the object-like macros of ``<math.h>`` need renaming."""
    return name + "_" if name in C_KEYWORDS or name in ("INFINITY", "NAN", "HUGE_VAL") else name


def snake(text: str) -> str:
    out = []
    for i, ch in enumerate(text):
        if ch.isupper() and i and (text[i - 1].islower() or (i + 1 < len(text) and text[i + 1].islower())):
            out.append("_")
        out.append(ch.lower())
    return "".join(out)


# -- math ---------------------------------------------------------------------------------------

MATH_FUNCTIONS = {  # math.<name>: (C function, arity, result type)
    "exp": ("exp", 1, FLOAT),
    "log": ("log", 1, FLOAT),
    "log10": ("log10", 1, FLOAT),
    "sqrt": ("sqrt", 1, FLOAT),
    "sin": ("sin", 1, FLOAT),
    "cos": ("cos", 1, FLOAT),
    "tan": ("tan", 1, FLOAT),
    "tanh": ("tanh", 1, FLOAT),
    "sinh": ("sinh", 1, FLOAT),
    "cosh": ("cosh", 1, FLOAT),
    "asin": ("asin", 1, FLOAT),
    "acos": ("acos", 1, FLOAT),
    "atan": ("atan", 1, FLOAT),
    "atan2": ("atan2", 2, FLOAT),
    "hypot": ("hypot", 2, FLOAT),
    "fabs": ("fabs", 1, FLOAT),
    "copysign": ("copysign", 2, FLOAT),
    "expm1": ("expm1", 1, FLOAT),
    "log1p": ("log1p", 1, FLOAT),
    "erf": ("erf", 1, FLOAT),
    "fma": ("fma", 3, FLOAT),  # the laws' fused_multiply_add (C99: rounded once, as llvm.fma)
    "isfinite": ("isfinite", 1, BOOL),
    "isnan": ("isnan", 1, BOOL),
    "isinf": ("isinf", 1, BOOL),
}
MATH_CONSTANTS = {"pi": math.pi, "e": math.e, "tau": math.tau, "inf": math.inf, "nan": math.nan}
BUILTINS = ("range", "abs", "min", "max", "float", "int", "bool", "len")
NUMBA_CASTS = {"int64": INT, "int32": INT, "intp": INT, "uint64": INT, "uint32": INT, "uintp": INT, "float64": FLOAT}
# what the integer casts keep unchanged (the C keeps every integer a long, as int64)
NUMBA_CAST_RANGES = {
    "int64": (-(2**63), 2**63 - 1),
    "intp": (-(2**63), 2**63 - 1),
    "int32": (-(2**31), 2**31 - 1),
    "uint64": (0, 2**63 - 1),  # beyond, Numba's unsigned values have no int64 of the same value
    "uintp": (0, 2**63 - 1),
    "uint32": (0, 2**32 - 1),
}
# operations the instrumented build counts (docs/export_c.md)
COUNTED = ("add", "mul", "div", "compare") + tuple(sorted({c for c, _, t in MATH_FUNCTIONS.values() if t == FLOAT}))


def helper_sources(prefix: str) -> dict[str, str]:
    """Small C helpers with Python's semantics, emitted when the code uses them (with the helpers
    they call, :data:`HELPER_NEEDS`, in :func:`helper_order`)."""
    return {
        "int64_bits": (
            f"static long {prefix}_int64_bits(unsigned long bits)\n{{\n"
            "    /* the long with these two's-complement bits: Numba's int64 arithmetic wraps, C's signed\n"
            "       overflow is undefined, so it is done on unsigned long and converted back */\n"
            "    return bits <= (unsigned long)-1 >> 1 ? (long)bits : -(long)~bits - 1;\n}"
        ),
        "wrapping_add": (
            f"static long {prefix}_wrapping_add(long a, long b)\n{{\n"
            f"    return {prefix}_int64_bits((unsigned long)a + (unsigned long)b);\n}}"
        ),
        "wrapping_sub": (
            f"static long {prefix}_wrapping_sub(long a, long b)\n{{\n"
            f"    return {prefix}_int64_bits((unsigned long)a - (unsigned long)b);\n}}"
        ),
        "wrapping_mul": (
            f"static long {prefix}_wrapping_mul(long a, long b)\n{{\n"
            f"    return {prefix}_int64_bits((unsigned long)a * (unsigned long)b);\n}}"
        ),
        "wrapping_neg": (
            f"static long {prefix}_wrapping_neg(long a)\n{{\n"
            f"    return {prefix}_int64_bits(0UL - (unsigned long)a);\n}}"
        ),
        "wrapping_abs": (
            f"static long {prefix}_wrapping_abs(long a)\n{{\n"
            f"    return a < 0 ? {prefix}_wrapping_neg(a) : a;  /* abs(INT64_MIN) is INT64_MIN, as in Numba */\n}}"
        ),
        "float_to_int": (
            f"static long {prefix}_float_to_int(double x)\n{{\n"
            "    /* int(x) truncates; NaN and values outside int64 give INT64_MIN, as the kernel on x86-64 */\n"
            "    return x >= -9223372036854775808.0 && x < 9223372036854775808.0 ? (long)x : "
            "(-9223372036854775807 - 1);\n}"
        ),
        "floordiv_int64": (
            f"static long {prefix}_floordiv_int64(long a, long b)\n{{\n"
            "    if (b == -1) {\n"
            "        return a < -9223372036854775807 ? 0 : -a;  /* Numba: INT64_MIN // -1 is 0 */\n"
            "    }\n"
            f"    return {prefix}_floordiv(a, b);\n}}"
        ),
        "mod_int64": (
            f"static long {prefix}_mod_int64(long a, long b)\n{{\n"
            f"    return b == -1 ? 0 : {prefix}_mod(a, b);  /* INT64_MIN % -1 overflows in C */\n}}"
        ),
        "fmin": f"static double {prefix}_fmin(double a, double b)\n{{\n    return b < a ? b : a;  /* Python's min */"
        "\n}",
        "fmax": f"static double {prefix}_fmax(double a, double b)\n{{\n    return b > a ? b : a;  /* Python's max */"
        "\n}",
        "labs": f"static long {prefix}_labs(long a)\n{{\n    return a < 0 ? -a : a;\n}}",
        "lmin": f"static long {prefix}_lmin(long a, long b)\n{{\n    return b < a ? b : a;\n}}",
        "lmax": f"static long {prefix}_lmax(long a, long b)\n{{\n    return b > a ? b : a;\n}}",
        "floordiv": (
            f"static long {prefix}_floordiv(long a, long b)\n{{\n    long q = a / b;  /* Python's a // b */\n"
            "    return (a % b != 0 && (a < 0) != (b < 0)) ? q - 1 : q;\n}"
        ),
        "mod": (
            f"static long {prefix}_mod(long a, long b)\n{{\n    long r = a % b;  /* Python's a % b */\n"
            "    return (r != 0 && (r < 0) != (b < 0)) ? r + b : r;\n}"
        ),
    }


HELPER_NEEDS = {
    "wrapping_add": ("int64_bits",),
    "wrapping_sub": ("int64_bits",),
    "wrapping_mul": ("int64_bits",),
    "wrapping_neg": ("int64_bits",),
    "wrapping_abs": ("wrapping_neg",),
    "floordiv_int64": ("floordiv",),
    "mod_int64": ("mod",),
}
# helpers that compute int64 and so need a 64-bit long
WIDE_HELPERS = {"int64_bits", "float_to_int", "floordiv_int64", "mod_int64"}


#: in a source whose integers need Numba's int64: a compiler whose long is narrower stops here
LONG_CHECK = (
    "/* The law's integers are Numba's int64: this file needs a 64-bit long (an error here means it is not). */\n"
    "typedef char {prefix}_long_has_64_bits[(unsigned long)-1 == 18446744073709551615UL ? 1 : -1];"
)


def helper_order(used) -> list[str]:
    """``used`` helpers in alphabetical order, each after the helpers it calls."""
    done: list[str] = []
    pending = sorted(used)
    while pending:
        ready = next(h for h in pending if all(n in done for n in HELPER_NEEDS.get(h, ())))
        done.append(ready)
        pending.remove(ready)
    return done


# -- the whole program --------------------------------------------------------------------------


@dataclass
class Specialization:
    """One C function: a Python function with its constant arguments and array shapes fixed."""

    cname: str
    function: Any
    params: list = field(default_factory=list)  # (cname, type) of the runtime parameters, Python order
    used: list = field(default_factory=list)  # indices into params that the body reads
    written: set = field(default_factory=set)  # indices of array parameters written
    accessed: set = field(default_factory=set)  # indices of array parameters whose elements are used
    uses_P: bool = False
    uses_S: bool = False
    pure: bool = True
    return_type: str | None = None
    body: list = field(default_factory=list)  # statements, after dead-code elimination
    declarations: list = field(default_factory=list)  # (cname, C declaration, declared where first assigned)
    param_decls: list = field(default_factory=list)  # C declarations of the used parameters
    calls: set = field(default_factory=set)  # cnames of the specialisations it calls
    return_bounds: Any = None  # an integer result: the interval it lies in
    done: bool = False


class Program:
    """Every C function, table and helper reached from one entry, and the struct fields used.

    ``mutable`` is the set of field roots that are written; the code refers to a field as
    ``S->...`` (state) if it is in it and ``P->...`` (parameters) otherwise. ``param_bounds``
    holds, per specialisation, the interval of each integer argument (of each element, for
    arrays) over its call sites. The exporter runs the translation until both settle
    (:func:`translate_settled`): first to find the written fields and the intervals, then with them.
    """

    def __init__(
        self,
        prefix: str,
        mutable: set,
        count: bool = False,
        overrides: dict | None = None,
        param_bounds: dict | None = None,
    ):
        self.prefix = prefix
        self.mutable = set(mutable)
        self.count = count
        self.overrides = overrides or {}  # name -> object, as kernel_for substitutes the controller's entries
        self.param_bounds: dict = dict(param_bounds or {})  # spec key -> per argument: interval or None
        self.widened: set = set()  # spec keys whose intervals grew after they were translated
        self.written: set = set()  # field roots written
        self.values: dict = {}  # path -> value of every field leaf the code refers to (arrays and floats)
        self.accessed: set = set()  # paths of the leaves it reads or writes (the structs' members)
        self.specs: dict = {}  # key -> Specialization
        self.order: list = []  # Specializations in definition order (callees first)
        self.names: set = set()
        self.helpers: set = set()
        self.tables: dict = {}  # cname -> (ctype, values)
        self.root_value: Any = None  # the named tuple at path () (for the order of the structs' members)
        self.reserved = {f"{prefix}_{name}" for name in helper_sources(prefix)}  # no function takes a helper's name

    def use_helper(self, name: str) -> None:
        """Emit the helper ``name`` and those it calls."""
        self.helpers.add(name)
        for needed in HELPER_NEEDS.get(name, ()):
            self.use_helper(needed)

    def function_name(self, label: str) -> str:
        base = f"{self.prefix}_{label}"
        name, k = base, 2
        while name in self.names or name in self.reserved:
            name, k = f"{base}_{k}", k + 1
        self.names.add(name)
        return name

    def field_code(self, path: tuple) -> tuple[str, str]:
        """``(C access, struct pointer name)`` of a field at ``path``."""
        holder = "S" if ("field",) + path in self.mutable else "P"
        return f"{holder}->" + ".".join(member_name(p) for p in path), holder

    def specialize(
        self, function, label: str, args: list, site: str, entry_name: str | None = None, arg_bounds=None
    ) -> Specialization:
        key = (function, tuple(_arg_key(a) for a in args))
        recorded = self.param_bounds.get(key)
        merged = tuple(
            None if new is None else new if old is None else hull(old, new)
            for old, new in zip(recorded or (None,) * len(args), arg_bounds or (None,) * len(args))
        )
        if merged != recorded:
            self.param_bounds[key] = merged
        spec = self.specs.get(key)
        if spec is not None:
            if not spec.done:
                raise TranslationError(f"{site}: {label} calls itself; recursion cannot be translated")
            if merged != recorded:
                self.widened.add(key)  # translated for narrower arguments: translate again
            return spec
        spec = Specialization(entry_name or self.function_name(label), function)
        self.specs[key] = spec
        FunctionTranslator(self, function, label, args, spec, merged).run()
        spec.done = True
        self.order.append(spec)
        return spec

    def table(self, name: str, values: tuple) -> Val:
        cname = f"{self.prefix}_{snake(name)}"
        dtype = FLOAT if any(isinstance(v, (float, np.floating)) for v in values) else INT
        self.tables[cname] = (dtype, values)
        return Val(cname, ArrayType(dtype, (len(values),), ("table", cname)), offset=literal(0))

    def reachable(self, entry: Specialization) -> list[Specialization]:
        by_name = {s.cname: s for s in self.order}
        keep, stack = set(), [entry.cname]
        while stack:
            name = stack.pop()
            if name in keep:
                continue
            keep.add(name)
            stack.extend(by_name[name].calls)
        return [s for s in self.order if s.cname in keep]


PROGRAM_PASSES, PROGRAM_WIDEN_AFTER = 24, 8


def translate_settled(translate_once):
    """``translate_once(mutable, param_bounds) -> (program, entry)``, run until the fields the code
    writes and the intervals of the functions' integer arguments no longer change (arguments whose
    intervals still grow after ``PROGRAM_WIDEN_AFTER`` passes are taken as any int64)."""
    mutable: set = set()
    bounds: dict = {}
    for passes in range(1, PROGRAM_PASSES + 1):
        program, entry = translate_once(mutable, bounds)
        if program.written == mutable and not program.widened:
            return program, entry
        mutable, bounds = set(program.written), dict(program.param_bounds)
        if passes >= PROGRAM_WIDEN_AFTER:
            for key in program.widened:
                bounds[key] = tuple(None if b is None else FULL for b in bounds[key])
    raise TranslationError("the fields written by the step and the intervals of its integers do not settle")


def _arg_key(arg: Val):
    if isinstance(arg.type, StructRef):
        return ("struct", arg.type.path)
    if isinstance(arg.type, (FunctionRef, Module, Builtin, TupleType)):
        return ("object", arg.type)
    if isinstance(arg.type, ArrayType):
        return ("array", arg.type.dtype, arg.type.shape)
    if arg.is_const:
        return (
            "const",
            type(arg.const).__name__,
            arg.const if not (isinstance(arg.const, float) and math.isnan(arg.const)) else "nan",
        )
    return ("scalar", arg.type)


# -- one function -------------------------------------------------------------------------------


def function_source(function) -> tuple[ast.FunctionDef, str, int]:
    """The function's AST, its file (short form) and the line of its first source line."""
    try:
        source = textwrap.dedent(inspect.getsource(function))
        path = inspect.getsourcefile(function) or "?"
    except (OSError, TypeError):
        raise TranslationError(
            f"{getattr(function, '__qualname__', function)}: no Python source to translate "
            "(defined interactively or compiled)"
        ) from None
    tree = ast.parse(source)
    node = tree.body[0]
    if not isinstance(node, ast.FunctionDef):
        raise TranslationError(f"{function.__qualname__}: not a plain function")
    file = Path(path).resolve()
    # fuzzyftc's own files as fuzzyftc/..., anyone else's by their name
    short = file.relative_to(PACKAGE.parent).as_posix() if file.is_relative_to(PACKAGE) else file.name
    return node, short, function.__code__.co_firstlineno


LOCAL_PASSES, LOCAL_WIDEN_AFTER = 128, 32


class FunctionTranslator:
    def __init__(self, program: Program, function, label: str, args: list, spec: Specialization, arg_bounds=None):
        self.program = program
        self.arg_bounds = list(arg_bounds or (None,) * len(args))
        self.function = function
        self.label = label
        self.spec = spec
        self.node, self.file, self.first_line = function_source(function)
        self.globals = dict(function.__globals__)
        if function.__closure__:
            self.globals.update(zip(function.__code__.co_freevars, (c.cell_contents for c in function.__closure__)))
        self.args = args

    # -- errors --------------------------------------------------------------------------------
    def where(self, node=None) -> str:
        line = self.first_line + (node.lineno - 1 if node is not None and hasattr(node, "lineno") else 0)
        return f"{self.function.__qualname__} ({self.file}:{line})"

    def fail(self, node, what: str) -> NoReturn:
        raise TranslationError(f"{self.where(node)}: {what}")

    # -- driver --------------------------------------------------------------------------------
    def run(self):
        fn = self.node
        a = fn.args
        if a.vararg or a.kwarg or a.kwonlyargs or a.posonlyargs:
            self.fail(fn, "only positional parameters can be translated")
        names = [p.arg for p in a.args]
        defaults = [None] * (len(names) - len(a.defaults)) + list(a.defaults)
        if len(self.args) > len(names):
            self.fail(fn, f"called with {len(self.args)} arguments for {len(names)} parameters")
        args = list(self.args)
        for k in range(len(args), len(names)):
            if defaults[k] is None:
                self.fail(fn, f"parameter {names[k]!r} has no argument")
            args.append(self.constant_expr(defaults[k]))
        self.param_names = names
        self.arg_bounds += [None] * (len(args) - len(self.arg_bounds))
        self.scan(fn)
        seeded: dict = {}
        seeded_bounds: dict = {}
        # widening of local types (int to float) converges in a pass or two. The intervals of the
        # integer locals settle when every read saw the final one; a local read before it is
        # updated in a loop (an accumulator) needs as many passes as the loops around its updates
        # run, a pass being one more iteration of each; those still growing after
        # LOCAL_WIDEN_AFTER passes are any int64
        for passes in range(1, LOCAL_PASSES + 1):
            self.setup(args, seeded, seeded_bounds)
            body = self.block(fn.body)
            if self.widened:
                seeded, seeded_bounds = dict(self.local_types), dict(self.local_bounds)
                continue
            unsettled = {c for c, seen in self.bounds_read.items() if seen - {self.local_bounds.get(c, FULL)}}
            if not unsettled or passes >= max(self.local_trips.get(c, 1) for c in unsettled):
                break
            seeded_bounds = dict(self.local_bounds)
            if passes >= LOCAL_WIDEN_AFTER:
                seeded_bounds.update(dict.fromkeys(unsettled, FULL))
        else:
            self.fail(fn, "the types of its locals do not settle")
        self.finish(body)

    def constant_expr(self, node) -> Val:
        if isinstance(node, ast.Constant) and isinstance(node.value, (bool, int, float)):
            return literal(node.value)
        self.fail(node, "only number defaults can be translated")

    def scan(self, fn):
        """Assignment counts and loop targets of every name (Python scoping is per function)."""
        self.assign_count: dict = {}
        self.loop_targets: set = set()
        for node in ast.walk(fn):
            for name in _identifiers(node):
                if not name.isascii():
                    self.fail(node, f"the name {name!r} is not ASCII, which C compilers need not accept")
            if isinstance(node, (ast.FunctionDef, ast.Lambda, ast.ClassDef)) and node is not fn:
                self.fail(node, "nested functions and classes cannot be translated")
            targets = []
            if isinstance(node, ast.Assign):
                targets = node.targets
            elif isinstance(node, (ast.AugAssign, ast.AnnAssign)):
                targets = [node.target]
            elif isinstance(node, ast.For):
                if isinstance(node.target, ast.Name):
                    self.loop_targets.add(node.target.id)
                    self.assign_count[node.target.id] = self.assign_count.get(node.target.id, 0) + 1
                continue
            elif isinstance(node, ast.NamedExpr):
                self.fail(node, "assignment expressions cannot be translated")
            for t in targets:
                for name in [t] if isinstance(t, ast.Name) else t.elts if isinstance(t, ast.Tuple) else []:
                    if isinstance(name, ast.Name):
                        self.assign_count[name.id] = self.assign_count.get(name.id, 0) + 1
        for name in self.loop_targets:
            if name in self.param_names:
                self.fail(fn, f"loop variable {name!r} is also a parameter")
        self.local_names = set(self.assign_count) | set(self.param_names)
        for name in self.local_names:
            if name.startswith(f"{self.program.prefix}_"):
                self.fail(fn, f"the local name {name!r} starts with the prefix of the C names; rename it")
        # a loop variable is read only inside loops over it, and assigned only by them, so that
        # C's scoping of `for (long j = ...)` agrees with Python's
        for node in ast.walk(fn):
            if isinstance(node, (ast.Assign, ast.AugAssign)):
                for t in node.targets if isinstance(node, ast.Assign) else [node.target]:
                    for name in [t] if isinstance(t, ast.Name) else t.elts if isinstance(t, ast.Tuple) else []:
                        if isinstance(name, ast.Name) and name.id in self.loop_targets:
                            self.fail(node, f"loop variable {name.id!r} is also assigned by an assignment")
        self._check_loop_scopes(fn.body, frozenset())

    def _check_loop_scopes(self, stmts, active):
        for stmt in stmts:
            if isinstance(stmt, ast.For) and isinstance(stmt.target, ast.Name):
                for sub in [stmt.iter]:
                    self._check_reads(sub, active)
                self._check_loop_scopes(stmt.body, active | {stmt.target.id})
                self._check_loop_scopes(stmt.orelse, active)
                continue
            for _field, value in ast.iter_fields(stmt):
                if isinstance(value, list) and value and isinstance(value[0], ast.stmt):
                    self._check_loop_scopes(value, active)
                elif isinstance(value, ast.AST):
                    self._check_reads(value, active)
                elif isinstance(value, list):
                    for v in value:
                        if isinstance(v, ast.AST):
                            self._check_reads(v, active)

    def _check_reads(self, node, active):
        for sub in ast.walk(node):
            if (
                isinstance(sub, ast.Name)
                and isinstance(sub.ctx, ast.Load)
                and sub.id in self.loop_targets
                and sub.id not in active
            ):
                self.fail(sub, f"loop variable {sub.id!r} is read outside its loop")

    def setup(self, args, seeded, seeded_bounds):
        self.widened = False
        self.local_types: dict = dict(seeded)  # name -> scalar type or ArrayType of a pointer local
        self.local_arrays: dict = {}  # name -> ArrayType of a local C array
        self.local_array_bounds: dict = {}  # name -> interval of the elements of an integer local array
        self.bindings: dict = {}  # name -> Val known at translation time
        self.loop_nonneg: dict = {}
        self.local_nonneg: dict = {}
        # integer locals: the interval of every value assigned (in this pass and the ones before),
        # the intervals that reads saw, the iterations of the loops around their assignments
        self.local_bounds: dict = dict(seeded_bounds)
        self.bounds_read: dict = {}
        self.local_trips: dict = {}
        self.trips: float = 1  # iterations of the loops around the statement being translated
        self.loop_bounds: dict = {}  # loop variable -> interval
        self.facts: dict = {}  # local -> interval it lies in where the conditions around hold
        self.param_elements: dict = {}  # index of an array parameter -> interval of its elements
        self.return_bounds = EMPTY
        self.spec.params = []
        self.spec.written, self.spec.accessed = set(), set()
        self.spec.calls = set()
        self.spec.pure = True
        self.returns: list = []
        self.pending: list = []
        for k, (name, arg) in enumerate(zip(self.param_names, args)):
            if arg.is_const or isinstance(arg.type, (StructRef, FunctionRef, Module, Builtin, TupleType)):
                self.bindings[name] = arg
                continue
            cname = c_name(name)
            bounds = self.arg_bounds[k] or FULL
            if isinstance(arg.type, ArrayType):
                t = ArrayType(arg.type.dtype, arg.type.shape, ("param", len(self.spec.params)))
                self.param_elements[len(self.spec.params)] = bounds
                self.spec.params.append((cname, t, k))
            else:
                if arg.type == INT:
                    self.local_bounds[cname] = hull(self.local_bounds.get(cname, EMPTY), bounds)
                self.spec.params.append((cname, arg.type, k))
        self.param_index = {c: i for i, (c, _, _) in enumerate(self.spec.params)}
        self.param_by_name = {self.param_names[k]: (c, t) for c, t, k in self.spec.params}

    # -- integer intervals -----------------------------------------------------------------------
    def note_assignment(self, cname: str, value: Val) -> None:
        """An integer local is assigned ``value``: its interval grows to hold it."""
        if value.type not in (INT, BOOL) or isinstance(self.local_types.get(cname), ArrayType):
            return
        self.local_bounds[cname] = hull(self.local_bounds.get(cname, EMPTY), bounds_of(value))
        self.local_trips[cname] = max(self.local_trips.get(cname, 1), self.trips)
        self.facts.pop(cname, None)  # what a condition said about it no longer holds

    def local_interval(self, cname: str):
        """The interval of an integer local where it is read (narrowed by the conditions around)."""
        bounds = self.local_bounds.get(cname, FULL)
        self.bounds_read.setdefault(cname, set()).add(bounds)
        return intersect(bounds, self.facts[cname]) if cname in self.facts else bounds

    def element_bounds(self, t: ArrayType):
        """The interval of an integer array's elements: a parameter field's values as exported (an
        integer parameter is structure: counts, offsets, indices), any int64 for a state field."""
        if t.dtype == BOOL:
            return (0, 1)
        if t.dtype != INT:
            return None
        kind = t.root[0] if t.root else None
        if kind == "field":
            if t.root in self.program.mutable:
                return FULL
            value = self.program.values.get(t.root[1:])
            return (int(value.min()), int(value.max())) if value is not None and value.size else EMPTY
        if kind == "table":
            values = [int(v) for v in self.program.tables[t.root[1]][1]]
            return (min(values), max(values))
        if kind == "local":
            return self.local_array_bounds.get(t.root[1], FULL)
        if kind == "param":
            return self.param_elements.get(t.root[1], FULL)
        return FULL

    def drop_facts(self, stmts) -> None:
        """Forget what conditions said about the locals that ``stmts`` assign (a loop body: its
        later iterations see the new values)."""
        stored = {n.id for s in stmts for n in ast.walk(s) if isinstance(n, ast.Name) and isinstance(n.ctx, ast.Store)}
        for name in stored:
            self.facts.pop(c_name(name), None)

    def with_facts(self, facts) -> None:
        for cname, lo, hi in facts:
            self.facts[cname] = intersect(self.facts.get(cname, FULL), (lo, hi))

    # -- marking accesses ------------------------------------------------------------------------
    def mark(self, array_type: ArrayType, write: bool, node):
        root = array_type.root
        if root and root[0] == "param":
            self.spec.accessed.add(root[1])
            if write:
                self.spec.written.add(root[1])
                self.spec.pure = False
        elif root and root[0] == "field":
            self.program.accessed.add(root[1:])
            if write:
                value = self.program.values.get(root[1:])
                if array_type.dtype == INT and value is not None and value.dtype != np.int64:
                    self.fail(node, f"writing into an array of {value.dtype} (the C array is long; make it int64)")
                self.program.written.add(root)
                self.spec.pure = False
        elif write:
            self.fail(node, "a tuple or constant table cannot be written")

    # -- statements ------------------------------------------------------------------------------
    def block(self, stmts) -> list:
        out: list = []
        for stmt in stmts:
            if terminates(out):
                break  # unreachable after a return
            out.extend(self.statement(stmt))
        return out

    def statement(self, node) -> list:
        """One Python statement as C statements; tuples passed as arguments in it are built just
        before it, as local arrays."""
        saved, self.pending = self.pending, []
        out = self._statement(node)
        pending, self.pending = self.pending, saved
        return pending + out

    def _statement(self, node) -> list:
        if isinstance(node, ast.Expr):
            if isinstance(node.value, ast.Constant) and isinstance(node.value.value, str):
                return []  # docstring
            if isinstance(node.value, ast.Call):
                v = self.expr(node.value)
                return [] if v.is_const or v.pure else [Effect(v)]
            self.fail(node, "an expression statement that is not a call")
        if isinstance(node, ast.Pass):
            return []
        if isinstance(node, ast.Assign):
            return self.assign(node)
        if isinstance(node, ast.AugAssign):
            return self.aug_assign(node)
        if isinstance(node, ast.If):
            test = self.test(node.test)
            if test.is_const:
                return self.block(node.body if test.const else node.orelse)
            saved = dict(self.facts)
            self.with_facts(test.facts)
            body = self.block(node.body)
            self.facts = dict(saved)
            orelse = self.block(node.orelse)
            self.facts = saved
            self.drop_facts(node.body + node.orelse)
            return [If(test, body, orelse)]
        if isinstance(node, ast.For):
            return self.for_loop(node)
        if isinstance(node, ast.While):
            if node.orelse:
                self.fail(node, "while ... else cannot be translated")
            saved = dict(self.facts)
            self.drop_facts(node.body)  # the condition is read again after the body ran
            test = self.test(node.test)
            if test.is_const and not test.const:
                self.facts = saved
                return []
            self.with_facts(test.facts)
            trips, self.trips = self.trips, math.inf
            body = self.block(node.body)
            self.trips = trips
            self.facts = saved
            self.drop_facts(node.body)
            return [While(test, body)]
        if isinstance(node, ast.Return):
            if node.value is None:
                self.returns.append(None)
                return [Return(None)]
            v = self.scalar(node.value, "a returned value")
            self.returns.append(v.type)
            if v.type == INT:
                self.return_bounds = hull(self.return_bounds, bounds_of(v))
            return [Return(v)]
        if isinstance(node, ast.Continue):
            return [Jump("continue")]
        if isinstance(node, ast.Break):
            return [Jump("break")]
        self.fail(node, f"the statement {type(node).__name__} cannot be translated")

    def assign(self, node: ast.Assign) -> list:
        out: list = []
        if len(node.targets) > 1:  # a = b = value: value once, then copies
            targets = [t for t in node.targets if isinstance(t, ast.Name)]
            if len(targets) != len(node.targets):
                self.fail(node, "chained assignment to anything but names")
            first = targets[0]
            out += self.assign_name(first.id, self.expr(node.value), node)
            for t in targets[1:]:
                out += self.assign_name(t.id, self.load_name(first.id, node), node)
            return out
        target = node.targets[0]
        if isinstance(target, ast.Tuple):
            if not isinstance(node.value, ast.Tuple) or len(node.value.elts) != len(target.elts):
                self.fail(node, "tuple assignment needs a tuple of the same length on the right")
            names = {t.id for t in target.elts if isinstance(t, ast.Name)}
            if len(names) != len(target.elts):
                self.fail(node, "tuple assignment to anything but distinct names")
            for value in node.value.elts:
                if any(isinstance(n, ast.Name) and n.id in names for n in ast.walk(value)):
                    self.fail(node, "tuple assignment whose right side reads its own targets")
            for element, value in zip(target.elts, node.value.elts):
                out += self.assign_name(cast(ast.Name, element).id, self.expr(value), node)
            return out
        if isinstance(target, ast.Name):
            return self.assign_name(target.id, self.expr(node.value), node)
        if isinstance(target, ast.Subscript):
            return [self.store(target, self.scalar(node.value, "a stored value"), "=", node)]
        self.fail(node, f"assignment to {type(target).__name__}")

    def assign_name(self, name: str, value: Val, node) -> list:
        single = self.assign_count.get(name, 0) == 1 and name not in self.param_names
        cname = c_name(name)
        if name in self.param_names:
            if name in self.bindings or isinstance(self.param_by_name[name][1], ArrayType):
                self.fail(node, f"parameter {name!r} is reassigned")
            if (
                value.type not in SCALARS
                or unify(self.param_by_name[name][1], value.type) != self.param_by_name[name][1]
            ):
                self.fail(node, f"parameter {name!r} is reassigned a value of another type")
            self.note_assignment(cname, value)
            return [SetLocal(cname, value)]
        if value.elements:  # a tuple literal: a local C array
            if not single:
                self.fail(node, f"tuple {name!r} is assigned more than once")
            dtype = FLOAT if any(e.type == FLOAT for e in value.elements) else INT
            t = ArrayType(dtype, (len(value.elements),), ("local", cname))
            self.local_arrays[cname] = t
            self.local_array_bounds[cname] = _elements_hull(value.elements)
            self.bindings[name] = Val(cname, t, names=frozenset({cname}), offset=literal(0))
            return [LocalArray(cname, list(value.elements))]
        if isinstance(value.type, (StructRef, FunctionRef, Module, Builtin, TupleType)) or value.is_const:
            if single:  # a name, which CPython does not fold: no longer a constant of the source
                self.bindings[name] = dataclasses.replace(value, source_constant=False)
                return []
            if not value.is_const or isinstance(value.type, TupleType):
                self.fail(node, f"{name!r} is assigned {_describe(value)} more than once")
        if value.type is None:
            self.fail(node, f"{name!r} is assigned the result of a function that returns nothing")
        if isinstance(value.type, ArrayType):
            t = value.type
            known = self.local_types.get(cname)
            if known is not None and known != t:
                self.fail(node, f"{name!r} is assigned arrays of different shapes or origins")
            self.local_types[cname] = t
            return [SetLocal(cname, value_pointer(value))]
        if value.type not in SCALARS:
            self.fail(node, f"{name!r} is assigned {_describe(value)}")
        known = self.local_types.get(cname)
        if known is None:
            self.local_types[cname] = value.type
        elif isinstance(known, ArrayType):
            self.fail(node, f"{name!r} holds an array and a number")
        elif unify(known, value.type) != known:
            self.local_types[cname] = unify(known, value.type)
            self.widened = True
        self.local_nonneg[cname] = single and value.nonneg
        self.note_assignment(cname, value)
        return [SetLocal(cname, value)]

    def aug_assign(self, node: ast.AugAssign) -> list:
        op = type(node.op)
        if isinstance(node.target, ast.Name):
            name = node.target.id
            cname = c_name(name)
            if name in self.bindings or (
                name in self.param_by_name and isinstance(self.param_by_name[name][1], ArrayType)
            ):
                self.fail(node, f"{name!r} cannot be updated in place")
            current = self.load_name(name, node)
            rhs = self.scalar(node.value, "an operand")
            full = self.binop(op, current, rhs, node)
            if name in self.param_by_name:
                known = self.param_by_name[name][1]
                if unify(known, full.type) != known:
                    self.fail(node, f"parameter {name!r} changes type")
            else:
                known = self.local_types[cname]
                if unify(known, full.type) != known:
                    self.local_types[cname] = unify(known, full.type)
                    self.widened = True
                self.local_nonneg[cname] = False
            self.note_assignment(cname, full)
            compound = self.compound(op, known, rhs, self.overflows(op, current, rhs))
            if compound:
                return [SetLocal(cname, rhs, compound)]
            return [SetLocal(cname, full)]
        if isinstance(node.target, ast.Subscript):
            element = self.subscript(node.target, write=True, also_read=True)
            rhs = self.scalar(node.value, "an operand")
            full = self.binop(op, element, rhs, node)
            if element.type != unify(element.type, full.type):
                self.fail(node, "an in-place update that stores a float into an integer array")
            compound = self.compound(op, element.type, rhs, self.overflows(op, element, rhs))
            if compound:
                return [Store(element.code, element.names, rhs, compound)]
            return [Store(element.code, element.names, full)]
        self.fail(node, f"in-place update of {type(node.target).__name__}")

    def compound(self, op, target_type, rhs, overflows: bool = False) -> str | None:
        """``x op= E`` in C is ``x = x op (E)``, as in Python, when the types need no conversion
        (and an integer result cannot overflow: else the full form calls a wrapping helper)."""
        if overflows:
            return None
        if self.program.count and (target_type == FLOAT or rhs.type == FLOAT):
            return None  # counted in its full form
        if op in (ast.Add, ast.Sub, ast.Mult) and (target_type == FLOAT or rhs.type != FLOAT):
            return {ast.Add: "+=", ast.Sub: "-=", ast.Mult: "*="}[op]
        if op is ast.Div and target_type == FLOAT:
            return "/="
        return None

    def store(self, target: ast.Subscript, value: Val, op: str, node) -> Store:
        element = self.subscript(target, write=True)
        if element.type == INT and value.type == FLOAT or element.type == BOOL and value.type != BOOL:
            self.fail(node, f"storing a {value.type} into an array of {element.type}")
        return Store(element.code, element.names, value, op)

    def for_loop(self, node: ast.For) -> list:
        if node.orelse:
            self.fail(node, "for ... else cannot be translated")
        if not isinstance(node.target, ast.Name):
            self.fail(node, "a for loop over anything but one name")
        it = node.iter
        if not (
            isinstance(it, ast.Call)
            and isinstance(it.func, ast.Name)
            and it.func.id == "range"
            and it.func.id not in self.local_names
            and not it.keywords
            and 1 <= len(it.args) <= 3
        ):
            self.fail(node, "a for loop over anything but range(...)")
        bounds = [self.integer(a, "a range bound") for a in it.args]
        if len(bounds) == 1:
            start, stop, step = literal(0), bounds[0], 1
        else:
            start, stop = bounds[0], bounds[1]
            step = 1
            if len(bounds) == 3:
                if not bounds[2].is_const or bounds[2].const == 0:
                    self.fail(node, "range(...) with a step that is not a non-zero constant")
                step = bounds[2].const
        if start.is_const and stop.is_const and len(range(start.const, stop.const, step)) == 0:
            return []
        out: list = []
        assigned = {
            n.id for sub in node.body for n in ast.walk(sub) if isinstance(n, ast.Name) and isinstance(n.ctx, ast.Store)
        }
        mutable_reads = (
            {c_name(a) for a in assigned} | {"S"} | {c for c, t, _ in self.spec.params if isinstance(t, ArrayType)}
        )
        if not stop.is_const and (stop.names & mutable_reads or not stop.pure):
            hoisted = f"{c_name(node.target.id)}_stop"  # set right before its loop, so loops may share it
            self.local_types[hoisted] = INT
            out.append(SetLocal(hoisted, stop))
            stop = Val(hoisted, INT, names=frozenset({hoisted}), nonneg=stop.nonneg, bounds=bounds_of(stop))
        var = c_name(node.target.id)
        nonneg = (start.nonneg and step > 0) or (step < 0 and stop.is_const and stop.const >= -1)
        (start_lo, start_hi), (stop_lo, stop_hi) = bounds_of(start), bounds_of(stop)
        if step > 0:
            values, trips = (start_lo, stop_hi - 1), max(0, -((start_lo - stop_hi) // step))
            counter_overflows = stop_hi - 1 + step > INT64_MAX
        else:
            values, trips = (stop_lo + 1, start_hi), max(0, -((stop_lo - start_hi) // -step))
            counter_overflows = stop_lo + 1 + step < INT64_MIN
        if counter_overflows:
            self.fail(node, f"range(...) with step {step} whose counter may leave int64 after the last iteration")
        saved = self.loop_nonneg.get(var), self.loop_bounds.get(var)
        self.loop_nonneg[var], self.loop_bounds[var] = nonneg, values
        saved_facts, saved_trips = dict(self.facts), self.trips
        self.drop_facts(node.body)
        self.trips = self.trips * trips if trips else 0
        body = self.block(node.body)
        self.trips, self.facts = saved_trips, saved_facts
        self.drop_facts(node.body)
        self.loop_nonneg.pop(var)
        self.loop_bounds.pop(var)
        if saved[0] is not None:
            self.loop_nonneg[var], self.loop_bounds[var] = saved
        out.append(For(var, start, stop, step, body))
        return out

    # -- expressions ----------------------------------------------------------------------------
    def scalar(self, node, what) -> Val:
        v = self.expr(node)
        if v.type not in SCALARS:
            self.fail(node, f"{what} must be a number, not {_describe(v)}")
        return v

    def integer(self, node, what) -> Val:
        v = self.scalar(node, what)
        if v.type == FLOAT:
            self.fail(node, f"{what} must be an integer")
        return v

    def test(self, node) -> Val:
        v = self.expr(node, test=True)
        if v.type not in SCALARS:
            self.fail(node, f"a condition must be a number or a comparison, not {_describe(v)}")
        if v.is_const:
            return literal(bool(v.const))
        return v

    def expr(self, node, test=False) -> Val:
        if isinstance(node, ast.Constant):
            if isinstance(node.value, int) and not isinstance(node.value, bool):
                if not INT64_MIN <= node.value <= INT64_MAX:
                    self.fail(node, f"the integer constant {node.value} does not fit Numba's int64")
                return dataclasses.replace(literal(node.value), source_constant=True)
            if isinstance(node.value, (bool, float)):
                return dataclasses.replace(literal(node.value), source_constant=True)
            self.fail(node, f"the constant {node.value!r}")
        if isinstance(node, ast.Name):
            return self.load_name(node.id, node)
        if isinstance(node, ast.Attribute):
            return self.attribute(self.expr(node.value), node.attr, node)
        if isinstance(node, ast.Subscript):
            return self.subscript(node)
        if isinstance(node, ast.BinOp):
            return self.binop(
                type(node.op), self.scalar(node.left, "an operand"), self.scalar(node.right, "an operand"), node
            )
        if isinstance(node, ast.UnaryOp):
            return self.unary(node, test)
        if isinstance(node, ast.BoolOp):
            return self.boolop(node, test)
        if isinstance(node, ast.Compare):
            return self.compare(node)
        if isinstance(node, ast.IfExp):
            cond = self.test(node.test)
            if cond.is_const:
                return self.expr(node.body if cond.const else node.orelse)
            a, b = self.scalar(node.body, "a branch"), self.scalar(node.orelse, "a branch")
            t = unify(a.type, b.type) if a.type != b.type else a.type
            return Val(
                f"{paren(cond, OR)} ? {paren(a, OR)} : {paren(b, COND)}",
                t,
                COND,
                names=cond.names | a.names | b.names,
                pure=cond.pure and a.pure and b.pure,
                nonneg=a.nonneg and b.nonneg,
                bounds=hull(bounds_of(a), bounds_of(b)) if t == INT else None,
            )
        if isinstance(node, ast.Call):
            return self.call(node)
        if isinstance(node, ast.Tuple):
            elements = tuple(self.scalar(e, "a tuple element") for e in node.elts)
            if all(e.is_const for e in elements):
                return Val(type=TupleType("<literal>"), const=tuple(e.const for e in elements))
            return Val(type="tuple", elements=elements)
        self.fail(node, f"the expression {type(node).__name__} cannot be translated")

    def load_name(self, name: str, node) -> Val:
        if name in self.bindings:
            return self.bindings[name]
        cname = c_name(name)
        if name in self.param_by_name:
            c, t = self.param_by_name[name]
            if isinstance(t, ArrayType):
                return Val(c, t, names=frozenset({c}), offset=literal(0))
            return Val(c, t, names=frozenset({c}), bounds=self.local_interval(c) if t == INT else None)
        if name in self.loop_targets and cname in self.loop_nonneg:
            bounds = self.loop_bounds[cname]
            return Val(cname, INT, names=frozenset({cname}), nonneg=self.loop_nonneg[cname], bounds=bounds)
        if name in self.local_names:
            t = self.local_types.get(cname)
            if t is None:
                self.fail(node, f"{name!r} is read before it is assigned")
            if isinstance(t, ArrayType):
                return Val(cname, t, names=frozenset({cname}), offset=literal(0))
            return Val(
                cname,
                t,
                names=frozenset({cname}),
                nonneg=self.local_nonneg.get(cname, False),
                bounds=self.local_interval(cname) if t == INT else None,
            )
        return self.global_value(name, node)

    def global_value(self, name: str, node) -> Val:
        if name in self.program.overrides:
            obj = self.program.overrides[name]
        elif name in self.globals:
            obj = self.globals[name]
        elif name in BUILTINS:
            return Val(type=Builtin(name))
        elif hasattr(builtins, name):
            self.fail(node, f"the builtin {name} cannot be translated (allowed: {', '.join(BUILTINS)})")
        else:
            self.fail(node, f"unknown name {name!r}")
        return self.object_value(obj, name, node)

    def object_value(self, obj, name: str, node) -> Val:
        if isinstance(obj, (int, np.integer)) and not isinstance(obj, (bool, np.bool_)):
            if not INT64_MIN <= int(obj) <= INT64_MAX:
                self.fail(node, f"{name!r} is the integer {int(obj)}, which does not fit Numba's int64")
        if isinstance(obj, (bool, int, float, np.bool_, np.integer, np.floating)):
            return literal(obj)
        if isinstance(obj, pytypes.ModuleType):
            if obj is math:
                return Val(type=Module("math"))
            if obj.__name__ == "numba":
                return Val(type=Module("numba"))
            self.fail(node, f"{name!r} is a module: the module {obj.__name__} cannot be translated")
        if getattr(obj, "__self__", None) is math and getattr(obj, "__name__", "") in MATH_FUNCTIONS:
            return Val(type=Builtin("math." + obj.__name__))  # from math import exp
        builtin = _substitute(obj)
        if builtin is not None:
            return Val(type=Builtin(builtin))
        if isinstance(obj, tuple) and obj and all(isinstance(v, (int, float)) and not isinstance(v, bool) for v in obj):
            if any(isinstance(v, int) and not INT64_MIN <= v <= INT64_MAX for v in obj):
                self.fail(node, f"{name!r} holds an integer that does not fit Numba's int64")
            return Val(type=TupleType(name), const=obj)
        function = python_function(obj)
        if function is not None:
            return Val(type=FunctionRef(function, label_of(function)))
        self.fail(node, f"{name!r} is a {type(obj).__name__}, which cannot be translated")

    def attribute(self, base: Val, attr: str, node) -> Val:
        t = base.type
        if isinstance(t, Module):
            if t.name == "math":
                if attr in MATH_CONSTANTS:
                    return literal(MATH_CONSTANTS[attr])
                if attr in MATH_FUNCTIONS:
                    return Val(type=Builtin("math." + attr))
                self.fail(node, f"math.{attr} cannot be translated")
            if attr in NUMBA_CASTS:
                return Val(type=Builtin("numba." + attr))
            self.fail(node, f"numba.{attr} cannot be translated")
        if isinstance(t, StructRef):
            if attr not in getattr(t.value, "_fields", ()):
                self.fail(node, f"{type(t.value).__name__} has no field {attr!r}")
            return self.field(t, attr, getattr(t.value, attr), node)
        if isinstance(t, ArrayType):
            if attr == "shape":
                return Val(type=TupleType("shape"), const=tuple(t.shape))
            if attr == "size":
                return literal(t.size)
            if attr == "ndim":
                return literal(len(t.shape))
            self.fail(node, f"the array attribute .{attr}")
        self.fail(node, f"the attribute .{attr} of {_describe(base)}")

    def field(self, parent: StructRef, attr: str, value, node) -> Val:
        path = parent.path + (attr,)
        if isinstance(value, tuple) and hasattr(value, "_fields"):
            return Val(type=StructRef(path, value))
        if isinstance(value, np.ndarray):
            dtype = array_dtype(value)
            if dtype is None:
                self.fail(node, f"field {attr!r}: arrays of {value.dtype} cannot be translated")
            code, holder = self.program.field_code(path)
            self.program.values[path] = value
            return Val(
                code,
                ArrayType(dtype, tuple(value.shape), ("field",) + path),
                names=frozenset({holder}),
                offset=literal(0),
            )
        if isinstance(value, (float, np.floating)) and not isinstance(value, bool):
            code, holder = self.program.field_code(path)
            self.program.values[path] = float(value)
            self.program.accessed.add(path)
            return Val(code, FLOAT, names=frozenset({holder}))
        if isinstance(value, (bool, int, np.integer, np.bool_)):
            if not isinstance(value, (bool, np.bool_)) and not INT64_MIN <= int(value) <= INT64_MAX:
                self.fail(node, f"field {attr!r} holds the integer {int(value)}, which does not fit Numba's int64")
            return literal(value)  # structure: folded into the code
        function = python_function(value)
        if function is not None:
            return Val(type=FunctionRef(function, label_of(function)))
        self.fail(node, f"field {attr!r} holds a {type(value).__name__}, which cannot be translated")

    def subscript(self, node: ast.Subscript, write=False, also_read=False) -> Val:
        base = self.expr(node.value)
        index_nodes = node.slice.elts if isinstance(node.slice, ast.Tuple) else [node.slice]
        if any(isinstance(i, ast.Slice) for i in index_nodes):
            self.fail(node, "slices cannot be translated (index the elements instead)")
        if isinstance(base.type, TupleType):
            if len(index_nodes) != 1:
                self.fail(node, "a tuple takes one index")
            idx = self.integer(index_nodes[0], "an index")
            values = base.const
            if idx.is_const:
                return literal(values[idx.const])
            if write:
                self.fail(node, "a tuple cannot be written")
            base = self.program.table(base.type.name, values)
        if base.elements:
            idx = self.integer(index_nodes[0], "an index")
            if idx.is_const and len(index_nodes) == 1:
                return base.elements[idx.const]
            self.fail(node, "a tuple literal indexed by a variable (assign it to a name first)")
        t = base.type
        if not isinstance(t, ArrayType):
            self.fail(node, f"indexing {_describe(base)}")
        if len(index_nodes) > len(t.shape):
            self.fail(node, f"{len(index_nodes)} indices into an array of {len(t.shape)} dimensions")
        offset = base.offset or literal(0)
        strides = t.strides()
        for d, inode in enumerate(index_nodes):
            idx = self.integer(inode, "an index")
            if idx.is_const and idx.const < 0:
                idx = literal(idx.const + t.shape[d])  # Python's wraparound of a constant index
            if idx.is_const and not 0 <= idx.const < t.shape[d]:
                self.fail(node, f"index {idx.const} is out of range for dimension {d} of size {t.shape[d]}")
            offset = self.binop(ast.Add, offset, self.binop(ast.Mult, idx, literal(strides[d]), inode), inode)
        rest = t.shape[len(index_nodes) :]
        if rest:  # a view
            return Val(
                base.code,
                ArrayType(t.dtype, rest, t.root),
                names=base.names | offset.names,
                offset=offset,
                pure=base.pure and offset.pure,
            )
        self.mark(t, write, node)
        if also_read:
            self.mark(t, False, node)
        code = f"{paren(Val(base.code, prec=_pointer_prec(base.code)), PRIMARY)}[{offset.code}]"
        return Val(code, t.dtype, names=base.names | offset.names, pure=offset.pure, bounds=self.element_bounds(t))

    def binop(self, op, a: Val, b: Val, node) -> Val:
        names = a.names | b.names
        pure = a.pure and b.pure
        if not a.pure and not b.pure:
            self.fail(node, "two operands with side effects (C does not fix the order Python evaluates them in)")
        if op is ast.Pow:
            self.fail(node, "** cannot be translated (write the product)")
        if op not in (ast.Add, ast.Sub, ast.Mult, ast.Div, ast.FloorDiv, ast.Mod):
            self.fail(node, f"the operator {op.__name__}")
        t = FLOAT if op is ast.Div else unify(a.type if a.type != BOOL else INT, b.type if b.type != BOOL else INT)
        if a.is_const and b.is_const:
            folded = self.fold(op, t, a, b, node)
            if folded is not None:
                return folded
        if t == INT:  # integer identities (exact): x + 0, 0 + x, x * 1, 1 * x, x * 0 of a pure x
            if op is ast.Add and a.is_const and a.const == 0:
                return b
            if op is ast.Add and b.is_const and b.const == 0:
                return a
            if op is ast.Sub and b.is_const and b.const == 0:
                return a
            if op is ast.Mult and (a.is_const and a.const == 0 or b.is_const and b.const == 0) and pure:
                return literal(0)
            if op is ast.Mult and b.is_const and b.const == 1:
                return a
            if op is ast.Mult and a.is_const and a.const == 1:
                return b
        if t == FLOAT and op in (ast.FloorDiv, ast.Mod):
            self.fail(node, "// and % of floats cannot be translated")
        if op in (ast.FloorDiv, ast.Mod):
            return self.division(op, a, b, names, pure, node)
        if t == INT and self.overflows(op, a, b):  # Numba's int64 wraps where C's long would overflow
            helper = {ast.Add: "wrapping_add", ast.Sub: "wrapping_sub", ast.Mult: "wrapping_mul"}[op]
            self.program.use_helper(helper)
            return Val(f"{self.program.prefix}_{helper}({a.code}, {b.code})", INT, names=names, pure=pure)
        nonneg = a.nonneg and b.nonneg and op in (ast.Add, ast.Mult)
        bounds = interval_arithmetic(op, bounds_of(a), bounds_of(b)) if t == INT else None
        sym = {ast.Add: "+", ast.Sub: "-", ast.Mult: "*", ast.Div: "/"}[op]
        prec = ADD if op in (ast.Add, ast.Sub) else MUL
        left = paren(a, prec)
        if op is ast.Div and a.type != FLOAT and b.type != FLOAT:
            left = f"(double){paren(a, UNARY)}"
        # integer addition is associative (no rounding), so a + (b + c) needs no parentheses
        right = paren(b, prec if (t == INT and op is ast.Add and b.type != FLOAT) else prec + 1)
        val = Val(f"{left} {sym} {right}", t, prec, names=names, pure=pure, nonneg=nonneg, bounds=bounds)
        if self.program.count and t == FLOAT:
            counter = {"+": "add", "-": "add", "*": "mul", "/": "div"}[sym]
            val = Val(f"(++{self.program.prefix}_op_counts.{counter}, {val.code})", t, names=names, pure=pure)
        return val

    def fold(self, op, t: str, a: Val, b: Val, node) -> Val | None:
        """``a op b`` of two constants as the compiled law computes it, or None (a division by zero,
        left to run time). Integers wrap as Numba's int64 do, except where both are constants of the
        source: CPython folds those itself, exactly, and Numba sees the result."""
        x, y = a.const, b.const
        if t == FLOAT:
            if op in (ast.FloorDiv, ast.Mod):
                return None  # float // and % are refused
            if op is ast.Div and not isinstance(x, float) and not isinstance(y, float):
                x, y = float(x), float(y)  # Numba divides the integers as doubles
            try:
                value = {ast.Add: x + y, ast.Sub: x - y, ast.Mult: x * y}[op] if op is not ast.Div else x / y
            except ZeroDivisionError:
                return None
            return literal(float(value))
        x, y = int(x), int(y)
        if op in (ast.FloorDiv, ast.Mod) and y == 0:
            return None
        exact = {
            ast.Add: lambda: x + y,
            ast.Sub: lambda: x - y,
            ast.Mult: lambda: x * y,
            ast.FloorDiv: lambda: 0 if (x, y) == (INT64_MIN, -1) else x // y,  # Numba's int64 division
            ast.Mod: lambda: x % y,
        }[op]()
        source = a.source_constant and b.source_constant
        if source and not INT64_MIN <= exact <= INT64_MAX:
            self.beyond_int64(node, exact)
        return dataclasses.replace(literal(wrap_int64(exact)), source_constant=source)

    def beyond_int64(self, node, value: int) -> NoReturn:
        self.fail(node, f"constant arithmetic that Python folds to {value}, which does not fit Numba's int64")

    def overflows(self, op, a: Val, b: Val) -> bool:
        """Whether the integer ``a op b`` (``+ - *``) may leave int64."""
        if op not in (ast.Add, ast.Sub, ast.Mult) or FLOAT in (a.type, b.type):
            return False
        return not fits_int64(interval_arithmetic(op, bounds_of(a), bounds_of(b)))

    def division(self, op, a: Val, b: Val, names, pure, node) -> Val:
        """Integer ``//`` and ``%`` with Python's signs; a divisor that may be zero is refused (the
        kernel raises ZeroDivisionError, C has no such thing), INT64_MIN by -1 is Numba's 0."""
        divisor, dividend = bounds_of(b), bounds_of(a)
        symbol = "//" if op is ast.FloorDiv else "%"
        if not is_empty(divisor) and divisor[0] <= 0 <= divisor[1]:
            self.fail(
                node,
                f"integer {symbol} by a value that may be zero (between {divisor[0]} and {divisor[1]}): "
                "the compiled law raises ZeroDivisionError there, which C cannot",
            )
        bounds = (
            FULL
            if dividend[0] == INT64_MIN and divisor[0] <= -1 <= divisor[1]
            else interval_arithmetic(op, dividend, divisor)
        )
        if a.nonneg and b.nonneg:
            sym = "/" if op is ast.FloorDiv else "%"
            code = f"{paren(a, MUL)} {sym} {paren(b, MUL + 1)}"
            return Val(code, INT, MUL, names=names, pure=pure, nonneg=True, bounds=bounds)
        helper = "floordiv" if op is ast.FloorDiv else "mod"
        if dividend[0] == INT64_MIN and divisor[0] <= -1 <= divisor[1]:
            helper += "_int64"  # INT64_MIN / -1 overflows in C
        self.program.use_helper(helper)
        return Val(
            f"{self.program.prefix}_{helper}({a.code}, {b.code})",
            INT,
            names=names,
            pure=pure,
            nonneg=op is ast.Mod and b.is_const and b.const > 0,
            bounds=bounds,
        )

    def unary(self, node: ast.UnaryOp, test) -> Val:
        if isinstance(node.op, ast.Not):
            v = self.test(node.operand)
            if v.is_const:
                return literal(not v.const)
            return Val(f"!{paren(v, UNARY)}", BOOL, UNARY, names=v.names, pure=v.pure)
        if (
            isinstance(node.op, ast.USub)
            and isinstance(node.operand, ast.Constant)
            and type(node.operand.value) is int
            and node.operand.value == -INT64_MIN
        ):
            return dataclasses.replace(literal(INT64_MIN), source_constant=True)  # CPython folds -9223372036854775808
        v = self.scalar(node.operand, "an operand")
        if isinstance(node.op, ast.UAdd):
            return v
        if isinstance(node.op, ast.USub):
            if v.is_const:
                value = -v.const if v.type != BOOL else -int(v.const)
                if v.type == FLOAT:
                    return literal(value)
                if v.source_constant and value > INT64_MAX:
                    self.beyond_int64(node, value)
                return dataclasses.replace(literal(wrap_int64(value)), source_constant=v.source_constant)
            lo, hi = bounds_of(v)
            if v.type != FLOAT and lo == INT64_MIN:  # -INT64_MIN overflows in C, wraps in Numba
                self.program.use_helper("wrapping_neg")
                return Val(f"{self.program.prefix}_wrapping_neg({v.code})", INT, names=v.names, pure=v.pure)
            inner = paren(v, UNARY)
            if inner.startswith("-"):
                inner = f"({inner})"
            return Val(
                f"-{inner}",
                v.type if v.type != BOOL else INT,
                UNARY,
                names=v.names,
                pure=v.pure,
                bounds=None if v.type == FLOAT else (-hi, -lo),
            )
        self.fail(node, f"the operator {type(node.op).__name__}")

    def boolop(self, node: ast.BoolOp, test) -> Val:
        is_and = isinstance(node.op, ast.And)
        kept: list = []
        for operand in node.values:
            v = self.test(operand) if test else self.expr(operand)
            if not test and v.type != BOOL:
                self.fail(node, "and/or of numbers outside a condition (Python would return an operand)")
            if v.is_const:
                if bool(v.const) != is_and:  # False in `and`, True in `or`: decides the whole
                    if all(k.pure for k in kept):
                        return literal(not is_and)
                    kept.append(literal(not is_and))
                    break
                continue  # True in `and`, False in `or`: no effect
            kept.append(v)
        if not kept:
            return literal(is_and)
        if len(kept) == 1:
            return kept[0]
        prec = AND if is_and else OR
        parts = [paren(v, prec + 1) if not is_and and v.prec == AND else paren(v, prec) for v in kept]
        if not is_and:  # -Wparentheses: && inside || gets its own parentheses
            parts = [f"({v.code})" if v.prec == AND else p for v, p in zip(kept, parts)]
        names = frozenset().union(*(v.names for v in kept))
        facts = sum((v.facts for v in kept), ()) if is_and else ()  # each operand of `and` holds
        return Val(
            (" && " if is_and else " || ").join(parts),
            BOOL,
            prec,
            names=names,
            pure=all(v.pure for v in kept),
            facts=facts,
        )

    def compare(self, node: ast.Compare) -> Val:
        symbols = {ast.Lt: "<", ast.LtE: "<=", ast.Gt: ">", ast.GtE: ">=", ast.Eq: "==", ast.NotEq: "!="}
        operands = [self.scalar(node.left, "a compared value")] + [
            self.scalar(c, "a compared value") for c in node.comparators
        ]
        parts = []
        for k, op in enumerate(node.ops):
            if type(op) not in symbols:
                self.fail(node, f"the comparison {type(op).__name__}")
            a, b = operands[k], operands[k + 1]
            if a.is_const and b.is_const:
                value = {
                    ast.Lt: a.const < b.const,
                    ast.LtE: a.const <= b.const,
                    ast.Gt: a.const > b.const,
                    ast.GtE: a.const >= b.const,
                    ast.Eq: a.const == b.const,
                    ast.NotEq: a.const != b.const,
                }[type(op)]
                if not value:
                    return literal(False)
                continue
            if 0 < k < len(node.ops) and not a.pure:
                self.fail(node, "a chained comparison whose middle operand has side effects")
            sym = symbols[type(op)]
            prec = REL if sym in ("<", "<=", ">", ">=") else EQ
            code = f"{paren(a, prec)} {sym} {paren(b, prec + 1)}"
            if self.program.count and FLOAT in (a.type, b.type):
                code = f"(++{self.program.prefix}_op_counts.compare, {code})"
                prec = PRIMARY
            facts = self.comparison_facts(sym, a, b)
            parts.append(Val(code, BOOL, prec, names=a.names | b.names, pure=a.pure and b.pure, facts=facts))
        if not parts:
            return literal(True)
        if len(parts) == 1:
            return parts[0]
        return Val(
            " && ".join(paren(p, AND + 1) for p in parts),
            BOOL,
            AND,
            names=frozenset().union(*(p.names for p in parts)),
            pure=all(p.pure for p in parts),
            facts=sum((p.facts for p in parts), ()),
        )

    def comparison_facts(self, sym: str, a: Val, b: Val) -> tuple:
        """What ``a sym b`` says about an integer local on either side, where it holds."""
        if a.type == FLOAT or b.type == FLOAT:
            return ()
        (a_lo, a_hi), (b_lo, b_hi) = bounds_of(a), bounds_of(b)
        on_a = {
            "<": (INT64_MIN, b_hi - 1),
            "<=": (INT64_MIN, b_hi),
            ">": (b_lo + 1, INT64_MAX),
            ">=": (b_lo, INT64_MAX),
            "==": (b_lo, b_hi),
        }.get(sym)
        on_b = {
            "<": (a_lo + 1, INT64_MAX),
            "<=": (a_lo, INT64_MAX),
            ">": (INT64_MIN, a_hi - 1),
            ">=": (INT64_MIN, a_hi),
            "==": (a_lo, a_hi),
        }.get(sym)
        facts = []
        for side, fact in ((a, on_a), (b, on_b)):
            if fact is not None and side.code in self.local_bounds and side.names == frozenset({side.code}):
                facts.append((side.code, *fact))
        return tuple(facts)

    # -- calls ---------------------------------------------------------------------------------
    def call(self, node: ast.Call) -> Val:
        if node.keywords:
            self.fail(node, "keyword arguments cannot be translated")
        if any(isinstance(a, ast.Starred) for a in node.args):
            self.fail(node, "*args cannot be translated")
        func = self.expr(node.func)
        t = func.type
        if isinstance(t, Builtin):
            return self.builtin(t.name, node)
        if isinstance(t, FunctionRef):
            args = [self.argument(a) for a in node.args]
            return self.call_function(t, args, node)
        self.fail(node, f"calling {_describe(func)}")

    def argument(self, node) -> Val:
        v = self.expr(node)
        if v.type is None:
            self.fail(node, "an argument that is the result of a function returning nothing")
        return v

    def call_function(self, ref: FunctionRef, args: list, node) -> Val:
        if sum(not a.pure for a in args) > 1:
            self.fail(node, "two arguments with side effects (C does not fix the order Python evaluates them in)")
        materialized = []
        for k, a in enumerate(args):
            if a.elements:  # a runtime tuple argument: a local C array
                params = ref.function.__code__.co_varnames[: ref.function.__code__.co_argcount]
                name = c_name(params[k]) if k < len(params) else "values"
                while name in self.local_arrays or name in self.local_types or name in self.param_index:
                    name += "_"
                dtype = FLOAT if any(e.type == FLOAT for e in a.elements) else INT
                t = ArrayType(dtype, (len(a.elements),), ("local", name))
                self.local_arrays[name] = t
                self.local_array_bounds[name] = _elements_hull(a.elements)
                materialized.append(LocalArray(name, list(a.elements)))
                args[k] = Val(name, t, names=frozenset({name}), offset=literal(0))
        if materialized:
            self.pending.extend(materialized)
        arg_bounds = [
            self.element_bounds(a.type)
            if isinstance(a.type, ArrayType)
            else bounds_of(a)
            if a.type == INT and not a.is_const
            else None
            for a in args
        ]
        spec = self.program.specialize(ref.function, ref.label, args, self.where(node), arg_bounds=arg_bounds)
        if not spec.pure:
            self.spec.pure = False
        call_args, names = [], set()
        if spec.uses_S:
            call_args.append("S")
            names.add("S")
        if spec.uses_P:
            call_args.append("P")
            names.add("P")
        for index, (cname, ptype, k) in enumerate(spec.params):
            a = args[k]
            if isinstance(ptype, ArrayType):
                if index in spec.accessed:
                    self.mark(a.type, False, node)
                if index in spec.written:
                    self.mark(a.type, True, node)
            if index in spec.used:
                v = value_pointer(a) if isinstance(a.type, ArrayType) else a
                call_args.append(v.code)
                names |= v.names
            elif not a.pure:
                self.fail(node, f"an argument with side effects for the unused parameter {cname!r}")
        code = f"{spec.cname}({', '.join(call_args)})"
        names.add(spec.cname)  # so that a call removed as dead code leaves its function out
        return Val(
            code,
            spec.return_type,
            names=frozenset(names),
            pure=spec.pure and all(a.pure for a in args),
            bounds=spec.return_bounds if spec.return_type == INT else None,
        )

    def builtin(self, name: str, node: ast.Call) -> Val:
        prefix = self.program.prefix
        if name.startswith("math."):
            cfunc, arity, rtype = MATH_FUNCTIONS[name[5:]]
            if len(node.args) != arity:
                self.fail(node, f"{name} takes {arity} arguments")
            args = [self.scalar(a, "an argument") for a in node.args]
            code = f"{cfunc}({', '.join(a.code for a in args)})"
            if self.program.count and rtype == FLOAT and cfunc != "fabs" and cfunc != "copysign":
                code = f"(++{prefix}_op_counts.{cfunc}, {code})"
            return Val(code, rtype, names=frozenset().union(*(a.names for a in args)), pure=all(a.pure for a in args))
        if name.startswith("numba."):
            if len(node.args) != 1:
                self.fail(node, f"{name} takes one argument")
            v = self.scalar(node.args[0], "an argument")
            target = NUMBA_CASTS[name[6:]]
            if target == INT:
                if v.type == FLOAT:
                    self.fail(node, f"{name} of a float")
                lo, hi = bounds_of(v)
                allowed = NUMBA_CAST_RANGES[name[6:]]
                if not is_empty((lo, hi)) and not (allowed[0] <= lo and hi <= allowed[1]):
                    self.fail(
                        node,
                        f"{name} of an integer that may be outside its range (between {lo} and {hi}): "
                        "Numba would wrap it, the C keeps a long",
                    )
                # unsigned casts are how the laws tell Numba an index is non-negative
                return Val(
                    v.code, INT, v.prec, v.const, v.names, v.pure, nonneg=v.nonneg or "uint" in name, bounds=(lo, hi)
                )
            return self.cast_float(v)
        if name == "range":
            self.fail(node, "range(...) outside a for loop")
        if name == "len":
            v = self.expr(node.args[0])
            if isinstance(v.type, ArrayType):
                return literal(v.type.shape[0])
            if isinstance(v.type, TupleType):
                return literal(len(v.const))
            self.fail(node, f"len of {_describe(v)}")
        args = [self.scalar(a, "an argument") for a in node.args]
        if name == "abs":
            if len(args) != 1:
                self.fail(node, "abs takes one argument")
            v = args[0]
            if v.is_const:
                return literal(abs(v.const) if v.type == FLOAT else wrap_int64(abs(int(v.const))))
            if v.type == FLOAT:
                return Val(f"fabs({v.code})", FLOAT, names=v.names, pure=v.pure)
            lo, hi = bounds_of(v)
            if lo == INT64_MIN:  # abs(INT64_MIN) overflows in C; Numba's is INT64_MIN
                self.program.use_helper("wrapping_abs")
                return Val(f"{prefix}_wrapping_abs({v.code})", INT, names=v.names, pure=v.pure)
            self.program.use_helper("labs")
            bounds = EMPTY if is_empty((lo, hi)) else (0 if lo <= 0 <= hi else min(abs(lo), abs(hi)), max(-lo, hi))
            return Val(f"{prefix}_labs({v.code})", INT, names=v.names, pure=v.pure, nonneg=True, bounds=bounds)
        if name in ("min", "max"):
            if len(args) < 2:
                self.fail(node, f"{name} of fewer than two numbers")
            acc = args[0]
            for v in args[1:]:
                t = unify(acc.type if acc.type != BOOL else INT, v.type if v.type != BOOL else INT)
                if acc.is_const and v.is_const:
                    acc = literal((min if name == "min" else max)(acc.const, v.const))
                    continue
                helper = ("f" if t == FLOAT else "l") + name
                self.program.use_helper(helper)
                acc = Val(
                    f"{prefix}_{helper}({acc.code}, {v.code})",
                    t,
                    names=acc.names | v.names,
                    pure=acc.pure and v.pure,
                    nonneg=acc.nonneg and v.nonneg if name == "min" else acc.nonneg or v.nonneg,
                    bounds=interval_arithmetic(name, bounds_of(acc), bounds_of(v)) if t == INT else None,
                )
            return acc
        if name == "float":
            return self.cast_float(args[0])
        if name == "int":
            v = args[0]
            if v.is_const:
                return literal(float_to_int64(v.const) if isinstance(v.const, float) else int(v.const))
            if v.type == FLOAT:  # truncation toward zero, as Python's int(); C's cast is undefined for NaN
                self.program.use_helper("float_to_int")
                return Val(f"{prefix}_float_to_int({v.code})", INT, names=v.names, pure=v.pure)
            return Val(v.code, INT, v.prec, names=v.names, pure=v.pure, nonneg=v.nonneg, bounds=bounds_of(v))
        if name == "bool":
            v = args[0]
            if v.is_const:
                return literal(bool(v.const))
            return Val(f"{paren(v, EQ + 1)} != 0", BOOL, EQ, names=v.names, pure=v.pure)
        self.fail(node, f"the function {name}")

    @staticmethod
    def cast_float(v: Val) -> Val:
        if v.is_const:
            return literal(float(v.const))
        if v.type == FLOAT:
            return v
        return Val(f"(double){paren(v, UNARY)}", FLOAT, UNARY, names=v.names, pure=v.pure)

    # -- the end: dead code, declarations ---------------------------------------------------------
    def finish(self, body):
        spec = self.spec
        types_ = [r for r in self.returns if r is not None]
        if types_ and len(types_) != len(self.returns):
            self.fail(self.node, "returns a value on some paths and nothing on others")
        if types_:
            rtype = types_[0]
            for r in types_[1:]:
                rtype = unify(rtype, r)
            if not terminates(body):
                self.fail(self.node, "may end without returning a value")
            spec.return_type = rtype
        else:
            spec.return_type = None
        spec.return_bounds = self.return_bounds if spec.return_type == INT else None
        body = eliminate_dead_code(body)
        names = statement_names(body)
        spec.used = [i for i, (c, _, _) in enumerate(spec.params) if c in names]
        spec.uses_P, spec.uses_S = "P" in names, "S" in names
        spec.calls = {name for name in names if name in self.program.names}
        decls = []
        at_site = _declared_at_first_assignment(body)
        for cname in sorted(assigned_names(body)):
            if cname in self.param_index:
                continue
            t = self.local_types.get(cname)
            if cname in self.local_arrays:
                a = self.local_arrays[cname]
                decls.append((cname, f"{C_SCALAR[a.dtype]} {cname}[{a.shape[0]}];", False))
            elif isinstance(t, ArrayType):
                const = "" if self.root_mutable(t.root) else "const "
                decls.append((cname, f"{const}{C_SCALAR[t.dtype]} *{cname}", cname in at_site))
            elif t in SCALARS:
                decls.append((cname, f"{C_SCALAR[t]} {cname}", cname in at_site))
        spec.declarations = decls
        spec.body = body
        spec.param_decls = []
        for index, (cname, t, _) in enumerate(spec.params):
            if index not in spec.used:
                continue
            if isinstance(t, ArrayType):
                const = "" if index in spec.written else "const "
                spec.param_decls.append(f"{const}{C_SCALAR[t.dtype]} *{cname}")
            else:
                spec.param_decls.append(f"{C_SCALAR[t]} {cname}")

    def root_mutable(self, root) -> bool:
        if root[0] == "param":
            return root[1] in self.spec.written
        if root[0] == "field":
            return root in self.program.mutable
        return False


def _elements_hull(elements):
    """The interval of a tuple's integer elements."""
    out = EMPTY
    for e in elements:
        out = hull(out, bounds_of(e))
    return out


def _identifiers(node):
    """The names a node brings into the C: variables, attributes (fields), parameters, functions."""
    if isinstance(node, ast.Name):
        yield node.id
    elif isinstance(node, ast.Attribute):
        yield node.attr
    elif isinstance(node, ast.arg):
        yield node.arg
    elif isinstance(node, ast.FunctionDef):
        yield node.name


def _declared_at_first_assignment(body) -> set:
    """Locals whose first mention is a plain assignment at the top level of the body: C declares
    them there (``double s = 0.0;``); the others are declared, initialised, at the top."""
    seen, out = set(), set()
    for s in body:
        if isinstance(s, SetLocal) and s.op == "=" and s.name not in seen and not (s.value.names & {s.name}):
            out.add(s.name)
        seen |= statement_names([s]) | assigned_names([s])
    return out


def _pointer_prec(code: str) -> int:
    return PRIMARY if all(c.isalnum() or c in "_->." for c in code) else ADD


def value_pointer(v: Val) -> Val:
    """The C pointer of an array value (its base plus its offset)."""
    offset = v.offset or literal(0)
    if offset.is_const and offset.const == 0:
        return Val(v.code, v.type, _pointer_prec(v.code), names=v.names, pure=v.pure, offset=literal(0))
    return Val(
        f"{v.code} + {paren(offset, ADD + 1)}",
        v.type,
        ADD,
        names=v.names | offset.names,
        pure=v.pure and offset.pure,
        offset=literal(0),
    )


def _substitute(obj) -> str | None:
    """The ``math`` function that stands in C for one of the kernel's arithmetic helpers: the
    fused multiply-add is C99's ``fma`` (the same single rounding), and the kernel's vectorisable
    exponential (:mod:`fuzzyftc.fuzzy.exponential`, within 1 ulp of ``math.exp``) is ``exp``."""
    from ..fuzzy.exponential import exp_nonpositive
    from ..numba_internals import fused_multiply_add

    if obj is fused_multiply_add:
        return "math.fma"
    if obj is exp_nonpositive:
        return "math.exp"
    return None


def python_function(obj):
    """The Python function behind a Numba dispatcher, a ``cfunc``, a plant's dynamics or a plain function."""
    if isinstance(obj, pytypes.FunctionType):
        return obj
    for attribute in ("py_func", "_pyfunc"):
        inner = getattr(obj, attribute, None)
        if isinstance(inner, pytypes.FunctionType):
            return inner
    return None


def label_of(function) -> str:
    return snake(function.__qualname__.replace(".", "_")).lstrip("_").replace("__", "_")


def array_dtype(value: np.ndarray) -> str | None:
    if value.dtype == np.float64:
        return FLOAT
    if value.dtype.kind in "iu" and value.dtype.itemsize <= 8:
        return INT
    if value.dtype == np.bool_:
        return BOOL
    return None


def _describe(v: Val) -> str:
    t = v.type
    if isinstance(t, ArrayType):
        return f"an array of shape {t.shape}"
    if isinstance(t, StructRef):
        return f"the structure {type(t.value).__name__}"
    if isinstance(t, FunctionRef):
        return f"the function {t.label}"
    if isinstance(t, (Module, Builtin)):
        return t.name
    if isinstance(t, TupleType) or v.elements:
        return "a tuple"
    return str(t)


# -- dead code ----------------------------------------------------------------------------------


def _walk(stmts):
    for s in stmts:
        yield s
        if isinstance(s, If):
            yield from _walk(s.body)
            yield from _walk(s.orelse)
        elif isinstance(s, (For, While)):
            yield from _walk(s.body)


def statement_names(stmts) -> set:
    """Every C identifier read anywhere in ``stmts``."""
    out: set = set()
    for s in _walk(stmts):
        if isinstance(s, SetLocal):
            out |= s.value.names
            if s.op != "=":
                out.add(s.name)
        elif isinstance(s, Store):
            out |= s.target_names | s.value.names
        elif isinstance(s, Effect):
            out |= s.value.names
        elif isinstance(s, If) or isinstance(s, While):
            out |= s.cond.names
        elif isinstance(s, For):
            out |= s.start.names | s.stop.names
        elif isinstance(s, Return) and s.value is not None:
            out |= s.value.names
        elif isinstance(s, LocalArray):
            for v in s.values:
                out |= v.names
    return out


def assigned_names(stmts) -> set:
    out = set()
    for s in _walk(stmts):
        if isinstance(s, SetLocal):
            out.add(s.name)
        elif isinstance(s, LocalArray):
            out.add(s.name)
    return out


def eliminate_dead_code(stmts):
    """Drop assignments to locals that nothing reads (their values have no side effects), then
    loops and branches left empty; repeat until nothing changes. Keeps the C free of variables
    that are set but not used (``-Wall -Werror``) after constant folding removed their readers."""
    while True:
        live = _live_names(stmts)
        new = _prune(stmts, live)
        if _same(new, stmts):
            return new
        stmts = new


def _live_names(stmts) -> set:
    essential = set()
    assignments: dict = {}
    for s in _walk(stmts):
        if isinstance(s, SetLocal):
            deps = set(s.value.names) | ({s.name} if s.op != "=" else set())
            assignments.setdefault(s.name, set()).update(deps)
            if not s.value.pure:
                essential |= deps
        elif isinstance(s, LocalArray):
            for v in s.values:
                assignments.setdefault(s.name, set()).update(v.names)
        elif isinstance(s, Store):
            essential |= s.target_names | s.value.names
        elif isinstance(s, Effect):
            essential |= s.value.names
        elif isinstance(s, (If, While)):
            essential |= s.cond.names
        elif isinstance(s, For):
            essential |= s.start.names | s.stop.names
        elif isinstance(s, Return) and s.value is not None:
            essential |= s.value.names
    live = set(essential)
    changed = True
    while changed:
        changed = False
        for name, deps in assignments.items():
            if name in live and not deps <= live:
                live |= deps
                changed = True
    return live


def _prune(stmts, live):
    out = []
    for s in stmts:
        if isinstance(s, SetLocal) and s.name not in live and s.value.pure:
            continue
        if isinstance(s, LocalArray) and s.name not in live:
            continue
        if isinstance(s, If):
            body, orelse = _prune(s.body, live), _prune(s.orelse, live)
            if not body and not orelse and s.cond.pure:
                continue
            if not body and orelse:  # if (!c) {...}
                cond = Val(f"!{paren(s.cond, UNARY)}", BOOL, UNARY, names=s.cond.names, pure=s.cond.pure)
                out.append(If(cond, orelse, []))
                continue
            out.append(If(s.cond, body, orelse))
            continue
        if isinstance(s, For):
            body = _prune(s.body, live)
            if not body or all(isinstance(b, Jump) and b.kind == "continue" for b in body):
                if s.start.pure and s.stop.pure:
                    continue
            out.append(For(s.var, s.start, s.stop, s.step, body))
            continue
        if isinstance(s, While):
            out.append(While(s.cond, _prune(s.body, live)))
            continue
        out.append(s)
    # `continue` as the last statement of a loop body does nothing
    return out


def _same(a, b) -> bool:
    return _count(a) == _count(b)


def _count(stmts) -> int:
    return sum(1 for _ in _walk(stmts))


# -- C text -------------------------------------------------------------------------------------


def emit_function(spec: Specialization, prefix: str, signature: str | None = None, void_params=()) -> str:
    """The C definition of ``spec`` (``signature`` replaces the generated one for the entry)."""
    rtype = C_SCALAR[spec.return_type] if spec.return_type else "void"
    if signature is None:
        params = (
            ([f"{prefix}_state *S"] if spec.uses_S else [])
            + ([f"const {prefix}_params *P"] if spec.uses_P else [])
            + spec.param_decls
        )
        signature = f"static {rtype} {spec.cname}({', '.join(params) or 'void'})"
    lines = [signature, "{"]
    for name in void_params:
        lines.append(f"    (void){name};")
    inline_decl = {c for c, _, at_site in spec.declarations if at_site}
    for _, decl, at_site in spec.declarations:
        if at_site:
            continue
        # initialised, so that no branch structure can leave one undefined (-Wmaybe-uninitialized)
        lines.append(f"    {decl}" if decl.endswith("];") else f"    {decl} = 0;")
    decl_of = {c: d for c, d, _ in spec.declarations}
    lines += _emit_block(spec.body, 1, inline_decl, decl_of)
    lines.append("}")
    return "\n".join(lines)


def _emit_block(stmts, depth, inline_decl, decl_of) -> list:
    pad = "    " * depth
    out = []
    for s in stmts:
        if isinstance(s, SetLocal):
            if s.op == "=" and s.name in inline_decl:
                out.append(f"{pad}{decl_of[s.name]} = {s.value.code};")
                inline_decl = inline_decl - {s.name}
            else:
                out.append(f"{pad}{s.name} {s.op} {s.value.code};")
        elif isinstance(s, Store):
            out.append(f"{pad}{s.target} {s.op} {s.value.code};")
        elif isinstance(s, LocalArray):
            for k, v in enumerate(s.values):
                out.append(f"{pad}{s.name}[{k}] = {v.code};")
        elif isinstance(s, Effect):
            out.append(f"{pad}{s.value.code};")
        elif isinstance(s, Return):
            out.append(f"{pad}return{(' ' + s.value.code) if s.value is not None else ''};")
        elif isinstance(s, Jump):
            out.append(f"{pad}{s.kind};")
        elif isinstance(s, If):
            out += _emit_if(s, depth, inline_decl, decl_of, first=True)
        elif isinstance(s, For):
            if s.step == 1:
                cond, inc = f"{s.var} < {paren(s.stop, REL + 1)}", f"++{s.var}"
            elif s.step == -1:
                cond, inc = f"{s.var} > {paren(s.stop, REL + 1)}", f"--{s.var}"
            else:
                cmp = "<" if s.step > 0 else ">"
                cond, inc = f"{s.var} {cmp} {paren(s.stop, REL + 1)}", f"{s.var} += {s.step}"
            out.append(f"{pad}for (long {s.var} = {s.start.code}; {cond}; {inc}) {{")
            out += _emit_block(s.body, depth + 1, inline_decl, decl_of)
            out.append(f"{pad}}}")
        elif isinstance(s, While):
            out.append(f"{pad}while ({s.cond.code}) {{")
            out += _emit_block(s.body, depth + 1, inline_decl, decl_of)
            out.append(f"{pad}}}")
    return out


def _emit_if(s: If, depth, inline_decl, decl_of, first) -> list:
    pad = "    " * depth
    out = [f"{pad}if ({s.cond.code}) {{"]
    out += _emit_block(s.body, depth + 1, inline_decl, decl_of)
    orelse = s.orelse
    while len(orelse) == 1 and isinstance(orelse[0], If):
        inner = orelse[0]
        out.append(f"{pad}}} else if ({inner.cond.code}) {{")
        out += _emit_block(inner.body, depth + 1, inline_decl, decl_of)
        orelse = inner.orelse
    if orelse:
        out.append(f"{pad}}} else {{")
        out += _emit_block(orelse, depth + 1, inline_decl, decl_of)
    out.append(f"{pad}}}")
    return out


def c_function(function, arg_types: list[str], name: str, prefix: str = "fz", bounds=None) -> str:
    """A self-contained C99 file defining ``name``: ``function`` translated for scalar arguments of
    ``arg_types`` (``"float"``, ``"int"``, ``"bool"``), with external linkage, and everything it
    calls. For functions that take numbers and return one (or nothing); the laws themselves are
    exported with their data by :mod:`fuzzyftc.export.c_code`. ``bounds`` may give, per argument,
    the interval ``(lo, hi)`` an integer argument lies in (None: any int64)."""
    params = inspect.signature(function).parameters
    args = [Val(c_name(p), t, names=frozenset({c_name(p)})) for p, t in zip(params, arg_types)]
    arg_bounds = [(b or FULL) if t == INT else None for t, b in zip(arg_types, bounds or [None] * len(args))]

    def translate_once(mutable, param_bounds):
        program = Program(prefix, mutable, param_bounds=param_bounds)
        entry = program.specialize(
            function, label_of(function), args, function.__qualname__, entry_name=name, arg_bounds=arg_bounds
        )
        return program, entry

    program, entry = translate_settled(translate_once)
    if entry.uses_P or entry.uses_S:
        raise TranslationError(f"{function.__qualname__}: reads data structures; export it with its scenario")
    rtype = C_SCALAR[entry.return_type] if entry.return_type else "void"
    declared = [f"{C_SCALAR[t]} {c}" for k, (c, t, _) in enumerate(entry.params)]
    unused = [entry.params[k][0] for k in range(len(entry.params)) if k not in entry.used]
    helpers = helper_sources(prefix)
    parts = [helpers[h] + "\n" for h in helper_order(program.helpers)]
    for cname, (dtype, values) in sorted(program.tables.items()):
        items = ", ".join(float_literal(float(v)) if dtype == FLOAT else int_literal(int(v)) for v in values)
        parts.append(f"static const {C_SCALAR[dtype]} {cname}[{len(values)}] = {{{items}}};\n")
    for spec in program.reachable(entry):
        if spec is not entry:
            parts.append(emit_function(spec, prefix) + "\n")
    parts.append(
        emit_function(entry, prefix, signature=f"{rtype} {name}({', '.join(declared) or 'void'})", void_params=unused)
    )
    if needs_64_bit_long("\n".join(parts), program.helpers):
        parts.insert(0, LONG_CHECK.format(prefix=prefix) + "\n")
    return "\n".join(["#include <math.h>", "", *parts]) + "\n"

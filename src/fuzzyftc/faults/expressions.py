"""Arithmetic expressions in scenario files, parsed by a whitelist and compiled to a stack program.

A fault's ``rho`` or ``ubar`` may be a string such as ``"(4 + x11)*cos(2*t) - (2 + x12)*sin(2*t)"``
(Table 6). The string is parsed with :func:`ast.parse` and every node is checked against a
whitelist: numbers, the names of time, states and inputs, ``+ - * / **``, unary minus and calls
of the math functions in ``FUNCTIONS``. Anything else (attribute access, subscripts other than
``x[i]``/``u[i]`` with a literal index, lambdas, comprehensions, keywords, unknown names,
strings, ...) is refused with a message naming it. Nothing is ever passed to ``eval``: the
checked tree is translated into a postfix program of op codes that the compiled loop runs on a
small stack (:func:`evaluate_program`).
"""

from __future__ import annotations

import ast
import math
from dataclasses import dataclass, field
from typing import NamedTuple

import numba
import numpy as np

from ..limits import MAX_EXPRESSION_LENGTH

# op codes
CONST, VAR, ADD, SUB, MUL, DIV, POW, NEG = range(8)
_UNARY = (
    "sin",
    "cos",
    "tan",
    "asin",
    "acos",
    "atan",
    "sinh",
    "cosh",
    "tanh",
    "exp",
    "log",
    "log10",
    "sqrt",
    "abs",
    "sign",
    "floor",
    "ceil",
    "step",
)
_BINARY = ("atan2", "min", "max", "hypot")
UNARY_BASE = 16
BINARY_BASE = 48
FUNCTIONS = {name: UNARY_BASE + i for i, name in enumerate(_UNARY)}
FUNCTIONS.update({name: BINARY_BASE + i for i, name in enumerate(_BINARY)})
CONSTANTS = {"pi": math.pi, "e": math.e}
MAX_STACK = 64
_BINOPS = {ast.Add: ADD, ast.Sub: SUB, ast.Mult: MUL, ast.Div: DIV, ast.Pow: POW}


class ExpressionError(ValueError):
    """An expression that the whitelist refuses or that does not parse."""


@dataclass(frozen=True)
class Program:
    """A compiled expression: postfix ``ops`` with their ``args`` (a constant or a variable index)."""

    source: str
    ops: np.ndarray
    args: np.ndarray
    uses: frozenset = field(default_factory=frozenset)

    @property
    def is_constant(self) -> bool:
        return not self.uses

    def __call__(self, variables) -> float:
        variables = np.ascontiguousarray(variables, dtype=np.float64).ravel()
        needed = int(max((self.args[p] for p in range(self.ops.size) if self.ops[p] == VAR), default=-1)) + 1
        if variables.size < needed:
            raise ExpressionError(
                f"expression {self.source!r} reads variable {needed - 1}, but {variables.size} variables were given"
            )
        stack = np.empty(MAX_STACK)
        return evaluate_program(self.ops, self.args, 0, self.ops.size, variables, stack)


def _clip(source: str, limit: int = 60) -> str:
    return source if len(source) <= limit else source[:limit] + f"... ({len(source):,} characters)"


def _allowed_text(variables) -> str:
    return (
        f"names {', '.join(variables)}, constants {', '.join(CONSTANTS)}, numbers, + - * / **, "
        f"and functions {', '.join(FUNCTIONS)}"
    )


def compile_expression(source, variables: dict[str, int], indexed: dict[str, tuple[int, int]] | None = None) -> Program:
    """Check ``source`` against the whitelist and compile it.

    Parameters
    ----------
    source : str or number
        The expression; a number compiles to a constant.
    variables : dict
        Allowed names and their index in the variables vector the loop passes in (e.g.
        ``{"t": 0, "x11": 1, ...}``).
    indexed : dict, optional
        Names allowed with a literal integer subscript, ``name -> (first index, length)``, e.g.
        ``{"x": (1, 4)}`` lets ``x[0]`` mean variable 1.

    Raises
    ------
    ExpressionError
        Naming the refused construct and what is allowed.
    """
    indexed = indexed or {}
    if isinstance(source, bool):
        raise ExpressionError(f"expected a number or an expression string, got {source!r}")
    if isinstance(source, (int, float)):
        if not math.isfinite(source):
            raise ExpressionError(f"{source!r} is not a finite number")
        return Program(str(source), np.array([CONST], np.int64), np.array([float(source)]))
    if not isinstance(source, str):
        raise ExpressionError(f"expected a number or an expression string, got {type(source).__name__}")
    if len(source) > MAX_EXPRESSION_LENGTH:
        raise ExpressionError(f"expression of {len(source):,} characters: at most {MAX_EXPRESSION_LENGTH:,}")
    try:
        tree = ast.parse(source.strip(), mode="eval")
    except SyntaxError as exc:
        raise ExpressionError(f"expression {_clip(source)!r} does not parse: {exc.msg}") from None
    except (RecursionError, MemoryError):
        raise ExpressionError(f"expression {_clip(source)!r} is nested too deeply to parse") from None
    ops: list[int] = []
    args: list[float] = []
    uses: set[str] = set()
    allowed = _allowed_text(list(variables) + [f"{k}[i]" for k in indexed])

    def refuse(what: str):
        raise ExpressionError(f"expression {_clip(source)!r} refused: {what} is not allowed; allowed: {allowed}")

    height = [0, 0]  # the program's stack: current and greatest height

    def push(op, arg):
        ops.append(op)
        args.append(arg)
        if op in (CONST, VAR):
            height[0] += 1
        elif op >= BINARY_BASE or op in (ADD, SUB, MUL, DIV, POW):
            height[0] -= 1
        height[1] = max(height[1], height[0])
        if height[1] > MAX_STACK:
            refuse(f"an expression that needs a stack deeper than {MAX_STACK} (nested this deep)")

    def emit(node, depth):
        if isinstance(node, ast.Constant):
            if isinstance(node.value, bool) or not isinstance(node.value, (int, float)):
                refuse(f"the literal {node.value!r}")
            push(CONST, float(node.value))
        elif isinstance(node, ast.Name):
            if node.id in variables:
                push(VAR, float(variables[node.id]))
                uses.add(node.id)
            elif node.id in CONSTANTS:
                push(CONST, CONSTANTS[node.id])
            else:
                refuse(f"the name {node.id!r}")
        elif isinstance(node, ast.Subscript):
            base = node.value
            index = node.slice
            if not (isinstance(base, ast.Name) and base.id in indexed):
                refuse("subscripting anything but " + (", ".join(indexed) or "nothing"))
            if not (isinstance(index, ast.Constant) and type(index.value) is int):
                refuse(f"the subscript of {base.id!r} (only a literal integer index)")
            first, length = indexed[base.id]
            if not 0 <= index.value < length:
                refuse(f"the index {base.id}[{index.value}] (valid: 0 to {length - 1})")
            push(VAR, float(first + index.value))
            uses.add(f"{base.id}[{index.value}]")
        elif isinstance(node, ast.BinOp):
            op = _BINOPS.get(type(node.op))
            if op is None:
                hint = " (use ** for powers)" if isinstance(node.op, ast.BitXor) else ""
                refuse(f"the operator {type(node.op).__name__}{hint}")
            emit(node.left, depth + 1)
            emit(node.right, depth + 1)
            push(op, 0.0)
        elif isinstance(node, ast.UnaryOp):
            if isinstance(node.op, ast.UAdd):
                emit(node.operand, depth + 1)
            elif isinstance(node.op, ast.USub):
                emit(node.operand, depth + 1)
                push(NEG, 0.0)
            else:
                refuse(f"the operator {type(node.op).__name__}")
        elif isinstance(node, ast.Call):
            if isinstance(node.func, ast.Attribute):
                refuse(f"attribute access ({ast.unparse(node.func)})")
            if not isinstance(node.func, ast.Name):
                refuse(f"calling a {type(node.func).__name__} (only named functions can be called)")
            name = node.func.id
            if name not in FUNCTIONS:
                refuse(f"a call of {name!r}")
            if node.keywords:
                refuse(f"keyword arguments in {name}()")
            code = FUNCTIONS[name]
            arity = 1 if code < BINARY_BASE else 2
            if len(node.args) != arity or any(isinstance(a, ast.Starred) for a in node.args):
                refuse(f"{name}() with {len(node.args)} arguments (it takes {arity})")
            for a in node.args:
                emit(a, depth + 1)
            push(code, 0.0)
        else:
            refuse(f"the construct {type(node).__name__}")

    try:
        emit(tree.body, 0)
    except RecursionError:
        raise ExpressionError(f"expression {_clip(source)!r} is nested too deeply") from None
    program = Program(source, np.asarray(ops, np.int64), np.asarray(args, np.float64), frozenset(uses))
    if program.is_constant:  # fold: a constant expression runs as one op
        value = program(np.zeros(1))
        if not math.isfinite(value):
            raise ExpressionError(f"expression {source!r} evaluates to {value}, not a finite number")
        program = Program(source, np.array([CONST], np.int64), np.array([value]))
    return program


# error_model="numpy": 1/0 gives inf (caught by the engine as a divergence), not an exception
@numba.njit(cache=True, error_model="numpy", inline="always")
def apply_binary(op, a, b):
    """The binary op code ``op`` (``ADD`` ... ``POW``, or a function from ``BINARY_BASE``) on ``a, b``.

    Shared by the interpreter and the compiled expressions (:mod:`fuzzyftc.faults.compiled`), which
    call it with a constant ``op``: one definition of each operation, the same bits in both."""
    if op == ADD:
        return a + b
    if op == SUB:
        return a - b
    if op == MUL:
        return a * b
    if op == DIV:
        return a / b
    if op == POW:
        return a**b
    if op == BINARY_BASE:
        return math.atan2(a, b)
    if op == BINARY_BASE + 1:
        return min(a, b)
    if op == BINARY_BASE + 2:
        return max(a, b)
    return math.hypot(a, b)


@numba.njit(cache=True, error_model="numpy", inline="always")
def apply_unary(f, a):
    """The function ``f = op - UNARY_BASE`` of ``FUNCTIONS`` on ``a`` (see :func:`apply_binary`)."""
    if f == 0:
        return math.sin(a)
    if f == 1:
        return math.cos(a)
    if f == 2:
        return math.tan(a)
    if f == 3:
        return math.asin(a)
    if f == 4:
        return math.acos(a)
    if f == 5:
        return math.atan(a)
    if f == 6:
        return math.sinh(a)
    if f == 7:
        return math.cosh(a)
    if f == 8:
        return math.tanh(a)
    if f == 9:
        return math.exp(a)
    if f == 10:
        return math.log(a)
    if f == 11:
        return math.log10(a)
    if f == 12:
        return math.sqrt(a)
    if f == 13:
        return abs(a)
    if f == 14:
        return 1.0 if a > 0.0 else (-1.0 if a < 0.0 else 0.0)
    if f == 15:
        return float(math.floor(a))
    if f == 16:
        return float(math.ceil(a))
    return 1.0 if a >= 0.0 else 0.0


@numba.njit(cache=True, error_model="numpy")
def evaluate_program(ops, args, start, stop, variables, stack):
    """Run the postfix program ``ops[start:stop]`` on ``variables``; returns its value."""
    sp = 0
    for p in range(start, stop):
        op = ops[p]
        if op == CONST:
            stack[sp] = args[p]
            sp += 1
        elif op == VAR:
            stack[sp] = variables[int(args[p])]
            sp += 1
        elif op == NEG:
            stack[sp - 1] = -stack[sp - 1]
        elif op < UNARY_BASE or op >= BINARY_BASE:
            sp -= 1
            stack[sp - 1] = apply_binary(op, stack[sp - 1], stack[sp])
        else:
            stack[sp - 1] = apply_unary(op - UNARY_BASE, stack[sp - 1])
    return stack[0]


class Programs(NamedTuple):
    """Many programs concatenated, as the compiled loop takes them: program ``p`` is
    ``ops[bounds[p]:bounds[p + 1]]`` with its ``args``."""

    ops: np.ndarray  # int
    args: np.ndarray  # float
    bounds: np.ndarray  # int


class ProgramTable:
    """Many programs concatenated into the flat arrays the kernel takes."""

    def __init__(self):
        self.ops: list[np.ndarray] = []
        self.args: list[np.ndarray] = []
        self.bounds = [0]

    def add(self, program: Program) -> int:
        self.ops.append(program.ops)
        self.args.append(program.args)
        self.bounds.append(self.bounds[-1] + program.ops.size)
        return len(self.bounds) - 2

    def arrays(self) -> Programs:
        ops = np.concatenate(self.ops) if self.ops else np.zeros(0, np.int64)
        args = np.concatenate(self.args) if self.args else np.zeros(0)
        return Programs(ops.astype(np.int64), args.astype(np.float64), np.asarray(self.bounds, np.int64))

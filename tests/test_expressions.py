"""Whitelisted fault expressions (SPEC 5): accepted ones compute what Python math computes,
refused ones raise ExpressionError naming the construct, and nothing refused ever runs."""

import builtins
import math

import numpy as np
import pytest

import fuzzyftc
from fuzzyftc.faults.expressions import CONST, ExpressionError, compile_expression

# The variables of the two-pendulum plant, in the kernel's order (engine._expression_names).
NAMES = {"t": 0, "x11": 1, "x12": 2, "x21": 3, "x22": 4, "u1": 5, "u2": 6}
INDEXED = {"x": (1, 4), "u": (5, 2)}


def compile_(source):
    return compile_expression(source, NAMES, INDEXED)


def vector(t, x11, x12, x21, x22, u1, u2):
    return np.array([t, x11, x12, x21, x22, u1, u2], dtype=float)


def step(a):
    return 1.0 if a >= 0 else 0.0


ACCEPTED = {
    "(4 + x11)*cos(2*t) - (2 + x12)*sin(2*t)":
        lambda t, x11, x12, x21, x22, u1, u2: (4 + x11) * math.cos(2 * t) - (2 + x12) * math.sin(2 * t),
    "(3 + tanh(-t + 50*x21)/10)/4":
        lambda t, x11, x12, x21, x22, u1, u2: (3 + math.tanh(-t + 50 * x21) / 10) / 4,
    "x[0]**2": lambda t, x11, x12, x21, x22, u1, u2: x11**2,
    "x[3] - u[1] * x[2]": lambda t, x11, x12, x21, x22, u1, u2: x22 - u2 * x21,
    "min(t, 2) + max(u1, -1)": lambda t, x11, x12, x21, x22, u1, u2: min(t, 2) + max(u1, -1),
    "-pi": lambda *v: -math.pi,
    "e**2": lambda *v: math.e**2,
    "step(t-5)": lambda t, *rest: step(t - 5),
    "sign(-2)": lambda *v: -1.0,
    "sign(x12)": lambda t, x11, x12, *rest: math.copysign(1.0, x12) if x12 != 0 else 0.0,
    "atan2(1, 2)": lambda *v: math.atan2(1, 2),
    "atan2(x11, x12)": lambda t, x11, x12, *rest: math.atan2(x11, x12),
    "hypot(x21, x22) / (1 + abs(u1))":
        lambda t, x11, x12, x21, x22, u1, u2: math.hypot(x21, x22) / (1 + abs(u1)),
    "sin(t) + 0.7*cos(t)": lambda t, *rest: math.sin(t) + 0.7 * math.cos(t),
    "0.7 * (t - 5.0)": lambda t, *rest: 0.7 * (t - 5.0),
    "exp(-t) * sqrt(1 + x11**2) - log(2 + t) + log10(3 + t)":
        lambda t, x11, *rest: math.exp(-t) * math.sqrt(1 + x11**2) - math.log(2 + t) + math.log10(3 + t),
    "floor(t) + ceil(x11) - cosh(x12) + sinh(x21/3) + tan(x22/5)":
        lambda t, x11, x12, x21, x22, u1, u2: (math.floor(t) + math.ceil(x11) - math.cosh(x12)
                                               + math.sinh(x21 / 3) + math.tan(x22 / 5)),
    "asin(x11/10) + acos(x12/10) + atan(u2)":
        lambda t, x11, x12, x21, x22, u1, u2: math.asin(x11 / 10) + math.acos(x12 / 10) + math.atan(u2),
    "+x11 - -x12": lambda t, x11, x12, *rest: x11 + x12,
    "2**3**2": lambda *v: 2.0**9,  # ** is right-associative
    "1 - 2 - 3": lambda *v: -4.0,  # - is left-associative
    "u1*u2/x22/2": lambda t, x11, x12, x21, x22, u1, u2: u1 * u2 / x22 / 2,
}

POINTS = [
    (0.0, math.pi / 6, 0.0, math.pi / 6, 0.5, 0.0, 0.0),
    (5.0, 0.1, -0.3, 0.02, 1.7, 2.5, -1.5),
    (7.3, -1.2, 2.4, -0.01, -2.2, -3.0, 4.0),
    (19.99, 0.8, 1.1, 0.3, 0.9, 0.25, 1.0),
    (2.0, -0.5, 0.5, 0.0, 3.0, -1.0, 2.0),
]


@pytest.mark.parametrize("source", list(ACCEPTED))
def test_accepted_expressions_match_python_math(source):
    program = compile_(source)
    for point in POINTS:
        expected = ACCEPTED[source](*point)
        got = program(vector(*point))
        assert abs(got - expected) <= 1e-14 * max(1.0, abs(expected)), (source, point, got, expected)


@pytest.mark.parametrize("source, value", [
    ("-pi", -math.pi),
    ("sign(-2)", -1.0),
    ("atan2(1, 2)", math.atan2(1, 2)),
    ("2*3 + 1", 7.0),
    ("sqrt(2)**2 / 2", math.sqrt(2) ** 2 / 2),
    ("(3 + tanh(-0.5 + 50*0.01)/10)/4", (3 + math.tanh(-0.5 + 50 * 0.01) / 10) / 4),
    ("max(min(1, 2), -5)", 1.0),
    ("step(-1) + step(0)", 1.0),
])
def test_constant_expressions_fold_to_one_op(source, value):
    program = compile_(source)
    assert program.is_constant
    assert program.ops.tolist() == [CONST]
    assert program.args.size == 1
    assert abs(program.args[0] - value) <= 1e-15 * max(1.0, abs(value))
    assert abs(program(vector(*POINTS[1])) - value) <= 1e-15 * max(1.0, abs(value))


def test_numbers_compile_to_constants():
    for value in (0.87, 3, -2.5, 0):
        program = compile_expression(value, NAMES, INDEXED)
        assert program.ops.tolist() == [CONST]
        assert program(vector(*POINTS[0])) == float(value)


def test_non_constant_expressions_are_not_folded():
    program = compile_("step(t-5)")
    assert not program.is_constant
    assert program.ops.size > 1
    assert program.uses == frozenset({"t"})
    assert compile_("x[0]**2 + u2").uses == frozenset({"x[0]", "u2"})


# refused source -> a fragment the message must contain (naming the offending construct)
REFUSED = {
    "__import__('os')": "'__import__'",
    "os.system('x')": "attribute",
    "x11.real": "Attribute",
    "(lambda: 1)()": "calling a Lambda",
    "lambda: 1": "Lambda",
    "[i for i in range(3)]": "ListComp",
    "open('f')": "'open'",
    "eval('1')": "'eval'",
    "exec('x = 1')": "'exec'",
    "unknown_name + 1": "'unknown_name'",
    "'abc'": "'abc'",
    "b'abc'": "b'abc'",
    "x[t]": "subscript",
    "x[-1]": "subscript",
    "x[True]": "subscript",
    "x[99]": "x[99]",
    "u[2]": "u[2]",
    "x11[0]": "subscripting",
    "t if t else 1": "IfExp",
    "t < 1": "Compare",
    "t and 1": "BoolOp",
    "not t": "Not",
    "~1": "Invert",
    "x11 ^ 2": "**",
    "x11 % 2": "Mod",
    "x11 // 2": "FloorDiv",
    "sin(t, 1)": "sin() with 2 arguments",
    "atan2(t)": "atan2() with 1 arguments",
    "sin(*[t])": "sin()",
    "sin(x=1)": "keyword",
    "True": "True",
    "None": "None",
    "1 + ": "does not parse",
    "": "does not parse",
    "(t := 1)": "NamedExpr",
    "{1: 2}": "Dict",
    "(1, 2)": "Tuple",
    "f'{t}'": "JoinedStr",
    "1j": "1j",
}


@pytest.mark.parametrize("source", list(REFUSED))
def test_refused_expressions_name_the_construct(source):
    with pytest.raises(ExpressionError) as info:
        compile_(source)
    # the message quotes the source; the construct must be named in the rest of it
    explanation = str(info.value).replace(repr(source), "<source>")
    assert REFUSED[source] in explanation, explanation
    assert isinstance(info.value, ValueError)


def test_lambda_call_message_names_the_lambda():
    """Refusing "(lambda: 1)()" is right, but the message says "(attribute access)", which names a
    construct the expression does not contain (expressions.py, the ast.Call branch of emit: any
    call whose func is not a Name gets the attribute-access wording). Documents that message bug.
    """
    with pytest.raises(ExpressionError) as info:
        compile_("(lambda: 1)()")
    explanation = str(info.value).replace(repr("(lambda: 1)()"), "<source>")
    assert "Lambda" in explanation or "lambda" in explanation, explanation
    assert "attribute" not in explanation, explanation


def test_power_hint_for_xor():
    with pytest.raises(ExpressionError, match=r"use \*\* for powers"):
        compile_("x11 ^ 2")


@pytest.mark.parametrize("value", [True, False, None, [1.0], float("inf"), float("nan")])
def test_non_expression_values_refused(value):
    with pytest.raises(ExpressionError):
        compile_expression(value, NAMES, INDEXED)


@pytest.mark.parametrize("source", ["log(0)", "sqrt(-1)", "10.0**400", "exp(1000)"])
def test_non_finite_constants_refused(source):
    with pytest.raises(ExpressionError, match="not a finite number"):
        compile_(source)


@pytest.mark.parametrize("source", ["1/0", "2 / (1 - 1)", "(1 + 2) / (3 - 3) + pi"])
def test_constant_division_by_zero_is_an_expression_error(source):
    """A constant sub-expression dividing by zero must be refused like log(0) or 10.0**400 are.

    Documents a bug: compile_expression folds a constant expression by running the compiled
    stack machine (evaluate_program), whose Numba default error model ("python") raises
    ZeroDivisionError; it escapes compile_expression as is (not an ExpressionError, so through
    load_scenario not a ScenarioError either).
    """
    with pytest.raises(ExpressionError):
        compile_(source)


def test_constant_division_by_zero_through_load_scenario():
    """Same bug, seen by a user: a scenario file with ubar = "1/0" must give a ScenarioError."""
    with pytest.raises(fuzzyftc.ScenarioError):
        fuzzyftc.load_scenario("paper-case3", {"faults.2.ubar": "1/0"})


def test_division_by_zero_at_run_time_is_inf_not_an_exception():
    """Run-time division by zero in an expression should follow IEEE (inf), as log(0) gives -inf
    and sqrt(-1) nan, so that the engine can report it as a divergence (SPEC 5).

    Documents the same bug at run time: evaluate_program raises ZeroDivisionError.
    """
    assert compile_("log(t)")(vector(*POINTS[0])) == -math.inf
    assert math.isnan(compile_("sqrt(t - 1)")(vector(*POINTS[0])))
    assert compile_("1/t")(vector(*POINTS[0])) == math.inf


def test_nesting_limit_counts_the_stack():
    deep = "(" * 40 + "t" + ")" * 40  # parentheses alone do not nest the tree
    assert compile_(deep)(vector(*POINTS[1])) == 5.0
    # 60 negations are a deep tree but need a stack of one: allowed (the old tree-depth rule
    # refused them, and a flat sum of 34 terms with them)
    assert compile_("-" * 60 + "t")(vector(*POINTS[1])) == 5.0
    assert compile_(" + ".join(["t"] * 34))(vector(*POINTS[1])) == 170.0
    # a right-nested sum keeps every left operand on the stack: 70 deep is refused
    with pytest.raises(ExpressionError, match="stack deeper than 64"):
        compile_("(t + " * 70 + "t" + ")" * 70)


# --------------------------------------------------------------------------------------------
# nothing refused ever runs
# --------------------------------------------------------------------------------------------

MARKER = "_fuzzyftc_expression_side_effect"


def side_effect_expressions(tmp_path):
    target = tmp_path / "created-by-expression"
    return [
        f"__import__('builtins').setattr(__import__('builtins'), '{MARKER}', 1)",
        f"setattr(__import__('builtins'), '{MARKER}', 1)",
        f"open('{target}', 'w')",
        f"__import__('pathlib').Path('{target}').touch()",
        f"__import__('os').system('touch {target}')",
        f"(lambda: open('{target}', 'w'))()",
        f"[open('{target}', 'w') for _ in (1,)]",
        f"exec(\"open('{target}', 'w')\")",
        f"t + open('{target}', 'w').write('x')",
        f"sin(open('{target}', 'w'))",
        f"x[open('{target}', 'w')]",
        f"sin(x=open('{target}', 'w'))",
    ], target


def test_refused_expressions_never_run(tmp_path, monkeypatch):
    calls = []
    real_eval, real_exec = builtins.eval, builtins.exec

    def spy_eval(*args, **kwargs):
        calls.append(("eval", args))
        return real_eval(*args, **kwargs)

    def spy_exec(*args, **kwargs):
        calls.append(("exec", args))
        return real_exec(*args, **kwargs)

    monkeypatch.setattr(builtins, "eval", spy_eval)
    monkeypatch.setattr(builtins, "exec", spy_exec)
    sources, target = side_effect_expressions(tmp_path)
    for source in sources:
        with pytest.raises(ExpressionError):
            compile_(source)
    monkeypatch.undo()
    assert not hasattr(builtins, MARKER)
    assert not target.exists()
    assert list(tmp_path.iterdir()) == []
    assert calls == []  # neither eval nor exec was called, for refused or accepted sources


def test_accepted_expressions_do_not_call_eval(monkeypatch):
    calls = []
    monkeypatch.setattr(builtins, "eval", lambda *a, **k: calls.append(a))
    monkeypatch.setattr(builtins, "exec", lambda *a, **k: calls.append(a))
    for source in ACCEPTED:
        compile_(source)
    monkeypatch.undo()
    assert calls == []


def test_side_effect_refused_through_scenario_loading(tmp_path):
    """End to end: a scenario whose fault expression would create a file is refused, nothing runs."""
    target = tmp_path / "pwned"
    for key in ("faults.2.ubar", "faults.3.rho"):
        with pytest.raises(fuzzyftc.ScenarioError) as info:
            fuzzyftc.load_scenario("paper-case3", {key: f"__import__('os').system('touch {target}')"})
        assert "__import__" in str(info.value)
        assert key.replace("faults.", "faults[").replace(".ubar", "].ubar").replace(".rho", "].rho") in str(info.value)
    assert not target.exists()

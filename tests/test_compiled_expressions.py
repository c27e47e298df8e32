"""Fault expressions compiled to machine code (faults/compiled.py) give the interpreter's bits:
every operation and function, random expression trees, and whole runs; structures are shared by
scenarios that differ in numbers only, and kept on disk for the next process."""

import json
import math
import os
import subprocess
import sys

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

import fuzzyftc
from fuzzyftc.faults import compiled as cx
from fuzzyftc.faults.expressions import _BINARY, _UNARY, MAX_STACK, ProgramTable, compile_expression

NAMES = {"t": 0, "x11": 1, "x12": 2, "x21": 3, "x22": 4, "u1": 5, "u2": 6}
INDEXED = {"x": (1, 4), "u": (5, 2)}
# points that reach every branch: zeros, negatives, poles, outside asin's domain, huge values
POINTS = np.array(
    [
        [0.0, 0.0, -0.0, 1.0, -1.0, 0.5, -0.5],
        [2.5, 0.3, -1.7, 4.0, 1e-300, -3.0, 250.0],
        [1e3, -2.0, 2.0, -0.999, 0.999, 1e308, -1e308],
        [-7.25, 1.5, math.pi, -math.pi / 2, 2.0, 0.0, 3.0],
        [np.nan, np.inf, -np.inf, 0.1, -0.1, 710.0, -746.0],
    ]
)


def table_of(sources):
    table = ProgramTable()
    for source in sources:
        table.add(compile_expression(source, NAMES, INDEXED))
    return table.arrays()


def evaluate_both(programs):
    """Every program at every point, by the interpreter and by the compiled function: (P, points) each."""
    interpreted, compiled = cx.interpreter(), cx.compiled_function(programs)
    stack = np.zeros(MAX_STACK)
    count = len(programs.bounds) - 1
    a = np.array([[interpreted(p, v, programs.args, programs.ops, programs.bounds, stack) for v in POINTS]
                  for p in range(count)])
    b = np.array([[compiled(p, v, programs.args, programs.ops, programs.bounds, stack) for v in POINTS]
                  for p in range(count)])
    return a, b


def same_bits(a, b):
    return np.array_equal(np.asarray(a).view(np.int64), np.asarray(b).view(np.int64))


# every operation, and each function of the whitelist, alone and composed
EVERY_OPERATION = [
    "x11 + x12", "x11 - x12", "x11 * x12", "x11 / x12", "x11 ** 2", "x21 ** x22", "-x11", "+x11 - -u1",
    "(4 + x11)*cos(2*t) - (2 + x12)*sin(2*t)", "(3 + tanh(-t + 50*x21)/10)/4", "1/t", "log(t)", "sqrt(t - 1)",
    "2**3**2", "x[0]**2 + u[1]", "pi * e", "3.5",
] + [f"{name}(x12 * 0.7 + t)" for name in _UNARY] + [f"{name}(x11, t - x22)" for name in _BINARY]


def test_every_operation_gives_the_interpreters_bits():
    a, b = evaluate_both(table_of(EVERY_OPERATION))
    assert same_bits(a, b)
    # and the interpreter computes what Python's math computes where both are defined
    assert a[EVERY_OPERATION.index("x11 / x12"), 1] == 0.3 / -1.7
    assert a[EVERY_OPERATION.index("1/t"), 0] == math.inf  # IEEE, not an exception, in both
    assert math.isnan(a[EVERY_OPERATION.index("sqrt(t - 1)"), 0])


def _trees(depth):
    leaf = st.one_of(st.sampled_from(list(NAMES) + ["x[2]", "u[0]", "pi"]),
                     st.floats(-10, 10, allow_nan=False).map(lambda v: f"({v!r})"))
    if depth == 0:
        return leaf
    sub = _trees(depth - 1)
    return st.one_of(
        leaf,
        st.tuples(sub, st.sampled_from(["+", "-", "*", "/", "**"]), sub).map(lambda t: f"({t[0]} {t[1]} {t[2]})"),
        st.tuples(st.sampled_from(_UNARY), sub).map(lambda t: f"{t[0]}({t[1]})"),
        st.tuples(st.sampled_from(_BINARY), sub, sub).map(lambda t: f"{t[0]}({t[1]}, {t[2]})"),
        sub.map(lambda s: f"-{s}"),
    )


def _valid(source):
    try:
        compile_expression(source, NAMES, INDEXED)
        return True
    except ValueError:  # a constant part that is not finite, refused before any run
        return False


@settings(max_examples=12, deadline=None)
@given(st.lists(_trees(4).filter(_valid), min_size=1, max_size=25))
def test_random_expression_trees_give_the_interpreters_bits(sources):
    a, b = evaluate_both(table_of(sources))
    assert same_bits(a, b)


def test_the_structure_ignores_numbers_and_sees_everything_else():
    base = cx.structure_key(table_of(["(4 + x11)*cos(2*t)", "0.7 * (t - 5.0)"]))
    assert cx.structure_key(table_of(["(3.25 + x11)*cos(9*t)", "1.5 * (t - 0.0)"])) == base
    assert cx.structure_key(table_of(["(4 + x12)*cos(2*t)", "0.7 * (t - 5.0)"])) != base  # another variable
    assert cx.structure_key(table_of(["(4 + x11)*sin(2*t)", "0.7 * (t - 5.0)"])) != base  # another function
    assert cx.structure_key(table_of(["0.7 * (t - 5.0)", "(4 + x11)*cos(2*t)"])) != base  # another order


def test_runs_give_the_same_bits_interpreted_and_compiled():
    """paper-case3 (Table 6's expressions) and a scenario with a state- and input-dependent rho."""
    for scenario in (
        fuzzyftc.load_scenario("paper-case3", {"sim.T": 8.0}),
        fuzzyftc.load_scenario("paper-case3", {"sim.T": 8.0, "faults.3.rho": "0.8 + 0.1*tanh(x[1] - u[0]/50)"}),
    ):
        a = fuzzyftc.simulate(scenario, expressions="interpreted")
        b = fuzzyftc.simulate(scenario, expressions="compiled")
        for name in ("x", "z", "u", "ua", "uf"):
            assert same_bits(getattr(a, name), getattr(b, name)), name
        assert a.metrics() == b.metrics()


def test_auto_compiles_a_shared_structure_once_and_keeps_every_entry_bit_identical(tmp_path, monkeypatch):
    monkeypatch.setenv("FUZZYFTC_CACHE_DIR", str(tmp_path))  # not compiled by an earlier test
    base = fuzzyftc.load_scenario("paper-case3", {"sim.T": 2.0})
    # numbers of the faults differ from run to run; their structure does not
    scenarios = [
        base.model_copy(update={"seed": i, "faults": [
            f.model_copy(update={"value": 1.0 + 0.1 * i}) if f.kind == "bias" else f for f in base.faults]})
        for i in range(cx.AUTO_AFTER + 6)
    ]
    from fuzzyftc.simulation.engine import compile_scenario

    key = cx.structure_key(compile_scenario(scenarios[0]).loop.programs)
    assert {cx.structure_key(compile_scenario(s).loop.programs) for s in scenarios} == {key}
    cx._compiled.pop(key, None)
    cx._uses.pop(key, None)
    assert cx.evaluator_for(compile_scenario(scenarios[0]).loop.programs, "auto")[1] is False  # first use
    batch = fuzzyftc.simulate_batch(scenarios, keep="metrics", workers=2)
    # compiled at the use after AUTO_AFTER (a run on the other thread may count once more while it
    # compiles); the runs after that find it compiled and are not counted
    assert key in cx._compiled and cx.AUTO_AFTER + 1 <= cx._uses[key] < len(scenarios)
    singles = [fuzzyftc.simulate(s, expressions="interpreted") for s in (scenarios[0], scenarios[-1])]
    assert batch[0].metrics() == singles[0].metrics()
    assert batch[-1].metrics() == singles[1].metrics()


def test_the_expressions_option_is_checked():
    scenario = fuzzyftc.load_scenario("paper-case3", {"sim.T": 0.1})
    for call in (lambda: fuzzyftc.simulate(scenario, expressions="jit"),
                 lambda: fuzzyftc.simulate_batch([scenario], expressions=3)):
        with pytest.raises(fuzzyftc.ScenarioError, match=r"expressions = .*allowed: 'auto', 'compiled', 'interpreted'"):
            call()


SCRIPT = """
import json, fuzzyftc
from fuzzyftc.faults import compiled as cx
from fuzzyftc.simulation.engine import compile_scenario
scenario = fuzzyftc.load_scenario("paper-case3", {"sim.T": 1.0})
auto_at_once = cx.evaluator_for(compile_scenario(scenario).loop.programs, "auto")[1]
r = fuzzyftc.simulate(scenario, expressions="compiled")
files = sorted(p.name for p in cx.cache_folder().rglob("*"))
print(json.dumps({"rmse": r.metrics()["outputs"]["y1"]["rmse"], "files": files, "auto": auto_at_once}))
"""


def test_a_compiled_structure_is_kept_on_disk_for_the_next_process(tmp_path):
    env = {**os.environ, "FUZZYFTC_CACHE_DIR": str(tmp_path / "cache")}
    runs = [json.loads(subprocess.run([sys.executable, "-c", SCRIPT], env=env, capture_output=True, text=True,
                                      check=True).stdout.strip().splitlines()[-1]) for _ in range(2)]
    # "auto" interprets a structure new to the machine, and uses at once one compiled before
    assert (runs[0].pop("auto"), runs[1].pop("auto")) == (False, True)
    assert runs[0] == runs[1]
    names = runs[0]["files"]
    assert any(n.startswith("structure_") and n.endswith(".py") for n in names)
    assert any(n.endswith(".nbi") for n in names)  # Numba's index of the machine code beside it
    # the generated module holds op codes and indices only: no text of the scenario
    (module,) = [p for p in (tmp_path / "cache" / "expressions").glob("structure_*.py")]
    assert "cos" not in module.read_text() and "apply_unary(1," in module.read_text()


def test_an_unwritable_cache_falls_back_to_the_interpreter(tmp_path, monkeypatch):
    blocked = tmp_path / "file"
    blocked.write_text("")
    monkeypatch.setenv("FUZZYFTC_CACHE_DIR", str(blocked))  # a file where the folder should be
    programs = table_of(["x11 * 3.0 + sin(t) * 1.25 - u2"])  # a structure of its own
    with pytest.warns(UserWarning, match="not compiled: cannot write"):
        assert cx.compiled_function(programs) is cx.interpreter()
    cx._compiled.pop(cx.structure_key(programs), None)


def test_a_single_run_never_waits_for_the_compiler(tmp_path, monkeypatch):
    """``simulate`` with "auto" (the explorer's drags, `fuzzyftc run`) interprets a structure no
    process has compiled, however often it runs, and uses it at once when one has."""
    monkeypatch.setenv("FUZZYFTC_CACHE_DIR", str(tmp_path))
    scenario = fuzzyftc.load_scenario("paper-case3", {"sim.T": 0.05, "faults.2.ubar": "x11 * 2.5 - u1 / 7"})
    from fuzzyftc.simulation.engine import compile_scenario

    programs = compile_scenario(scenario).loop.programs
    key = cx.structure_key(programs)
    cx._compiled.pop(key, None)
    for _ in range(cx.AUTO_AFTER + 4):
        fuzzyftc.simulate(scenario)
    assert key not in cx._compiled and cx.evaluator_for(programs, "available")[1] is False
    cx.compiled_function(programs)  # as a batch or another process would
    assert cx.evaluator_for(programs, "available")[1] is True

"""``fuzzyftc export-c``: the controllers as C99, each checked against the simulation it came from.

- every kind exports, compiles with ``-std=c99 -Wall -Wextra -Werror -pedantic``, and runs in
  closed loop with the simulated plant (the same compiled loop, the C step called through a
  function pointer) within 1e-9 of the kernel's sampled mode on the three paper cases over the
  papers' 20 s; SMC with its default boundary layer over 1.2 s only, because that loop chatters at
  the sample rate and amplifies any last-bit difference (the kernel against itself with x(0) moved
  by one ulp passes 1e-9 at 1.45 s, asserted here), and with ``tanh`` switching over 20 s; so do
  DAFFTTC's robust options and the filtered fuzzy input (A4); a C step whose sample time is
  changed by 10 % is caught by the same check;
- the generated replay program passes on the recorded trajectory and fails on a tampered one;
- the instrumented build counts what the law does: ``exp`` per step is the number of fuzzy sets
  (the basis is shared), and the multiplications grow with the sets as the law's loops say;
- refusals: a law with an untranslatable construct gets one line naming the function, its file
  and line, and exit 2 from the command line;
- where C and Python differ (``%``, ``//``, ``min``, ``max`` with NaN, ``int()``), the translated
  code computes what Python computes.
"""

import ctypes
import dataclasses
import json
import math
import re
import subprocess
import sys
from pathlib import Path
from typing import Literal, NamedTuple

import numpy as np
import pytest
from typer.testing import CliRunner

import fuzzyftc
from fuzzyftc.cli import EXIT_BAD_INPUT, app
from fuzzyftc.controllers import Controller, ControllerConfig, register_controller
from fuzzyftc.export.c_code import COMPILE_FLAGS, ExportError, generate
from fuzzyftc.export.command import EXIT_CHECK_FAILED
from fuzzyftc.export.closed_loop import (build_library, closed_loop_check, compile_c, load_step,
                                         one_ulp_sensitivity, run_with_c)
from fuzzyftc.export.files import export_c
from fuzzyftc.export.footprint import operation_counts
from fuzzyftc.export.translate import TranslationError, c_function
from fuzzyftc.simulation.engine import compile_scenario, run_compiled

CASES = ["paper-case1", "paper-case2", "paper-case3"]
KINDS = ["daffttc", "adaptive-fuzzy", "pid", "smc", "computed-torque"]
TOLERANCE = 1e-9  # the bound on the closed-loop difference to the kernel
STRICT = COMPILE_FLAGS.split()
runner = CliRunner()


# the default SMC (sat, phi = 0.2, k = 30) chatters at dt = 0.01: its loop amplifies one ulp past
# 1e-9 within 1.45 s (benchmarks/export_c_closed_loop.py), so no second implementation can follow it
# longer unless it rounds exactly as the kernel does
SMC_HORIZON = 1.2


def scenario_for(kind, case, **overrides):
    base = {} if kind == "daffttc" else {"controller.kind": kind}
    if kind == "smc" and "controller.switching" not in overrides:
        base["sim.T"] = SMC_HORIZON
    return fuzzyftc.load_scenario(case, {**base, **overrides})


def compile_strict(tmp_path, generated):
    (tmp_path / generated.header_name).write_text(generated.header)
    (tmp_path / generated.source_name).write_text(generated.source)
    return compile_c([tmp_path / generated.source_name], tmp_path / "controller.o", ["-c", *STRICT])


# ---------------------------------------------------------------------------------------------
# closed loop against the kernel
# ---------------------------------------------------------------------------------------------


@pytest.mark.parametrize("case", CASES)
@pytest.mark.parametrize("kind", KINDS)
def test_exported_kind_compiles_strictly_and_reproduces_the_kernel_in_closed_loop(kind, case, tmp_path):
    sc = scenario_for(kind, case)
    compile_strict(tmp_path, generate(sc))
    check = closed_loop_check(sc, tmp_path / "check")
    assert check.kind == kind
    assert check.samples == sc.sim.steps + 1  # the whole horizon, nothing diverged
    assert check.max_state_difference <= TOLERANCE
    assert check.max_command_difference <= TOLERANCE
    assert check.max_applied_difference <= TOLERANCE


@pytest.mark.parametrize("case", CASES)
def test_smc_with_smooth_switching_reproduces_the_kernel_over_20_s(case, tmp_path):
    check = closed_loop_check(scenario_for("smc", case, **{"controller.switching": "tanh"}), tmp_path)
    assert check.samples == 2001 and check.max_difference <= TOLERANCE


def test_default_smc_loop_amplifies_one_ulp_after_the_tested_horizon():
    # 4 s: the kernel without fast-math (exact IEEE rounding) has the one ulp at 7e-4 after 3 s, 0.15 after 4 s
    sc = fuzzyftc.load_scenario("paper-case1", {"controller.kind": "smc", "sim.T": 4.0})
    spread, since = one_ulp_sensitivity(sc)
    assert SMC_HORIZON < since < 4.0 and spread > 1e-3  # chaotic, but not before the horizon tested
    calm, never = one_ulp_sensitivity(scenario_for("smc", "paper-case1", **{"controller.switching": "tanh"}))
    assert calm < 1e-12 and never == math.inf


ROBUST = {
    "sigma-modification, projections, dead zone, tanh": {
        "controller.leakage": "sigma", "controller.leakage_gain": 0.1, "controller.theta_radius": 0.5,
        "controller.eps_hat_max": 0.8, "controller.dead_zone": 0.01, "controller.robust_term": "tanh"},
    "e-modification, sat": {"controller.leakage": "e", "controller.leakage_gain": 0.05,
                            "controller.robust_term": "sat"},
    "filtered fuzzy input, actuator limit, substeps": {
        "fuzzy.inputs": "state+filtered", "actuator.limit": 4.0, "sim.mode": "sampled", "sim.substeps": 2},
}


@pytest.mark.parametrize("options", list(ROBUST))
def test_daffttc_robust_options_reproduce_the_kernel(options, tmp_path):
    sc = fuzzyftc.load_scenario("paper-case3", {"sim.T": 10.0, **ROBUST[options]})
    generated = generate(sc)
    compile_strict(tmp_path, generated)
    assert generated.filtered == (sc.fuzzy.inputs == "state+filtered")
    check = closed_loop_check(sc, tmp_path / "check")
    assert check.samples == 1001
    assert check.max_difference <= TOLERANCE


def test_the_closed_loop_check_sees_a_wrong_controller(tmp_path):
    # the same C with dt = 0.011 in its parameters: Euler and references now run 10 % fast
    sc = fuzzyftc.load_scenario("paper-case2", {"sim.T": 6.0})
    generated = generate(sc)
    assert generated.source.count(".dt = 0.01,") == 1
    generated.source = generated.source.replace(".dt = 0.01,", ".dt = 0.011,")
    data, _lib = load_step(build_library(generated, tmp_path), "fz")
    compiled = compile_scenario(generated.scenario)
    kernel, with_c = run_compiled(compiled, 1), run_with_c(compiled, data)
    assert np.max(np.abs(with_c.x - kernel.x)) > 1e-3


# ---------------------------------------------------------------------------------------------
# the replay program
# ---------------------------------------------------------------------------------------------


@pytest.mark.parametrize("kind", KINDS)
def test_replay_program_passes_on_the_recording_and_fails_on_a_tampered_one(kind, tmp_path):
    files = export_c(scenario_for(kind, "paper-case3", **{"sim.T": 2.0}), tmp_path)
    assert files.samples == 201
    program = compile_c([files.source, files.replay], tmp_path / "replay", STRICT)
    done = subprocess.run([str(program), str(files.trajectory)], capture_output=True, text=True)
    assert done.returncode == 0, done.stdout + done.stderr
    assert re.search(r"201 samples replayed: .* PASS", done.stdout)
    worst = float(re.search(r"= ([0-9.e+-]+) at sample", done.stdout).group(1))
    assert worst <= 1e-9
    # one command changed by 1e-6 in row 100: the replay must fail there
    lines = files.trajectory.read_text().splitlines()
    cells = lines[101].split(",")
    cells[-1] = repr(float(cells[-1]) + 1e-6 * max(1.0, abs(float(cells[-1]))))
    lines[101] = ",".join(cells)
    tampered = tmp_path / "tampered.csv"
    tampered.write_text("\n".join(lines) + "\n")
    done = subprocess.run([str(program), str(tampered)], capture_output=True, text=True)
    assert done.returncode == 1 and "FAIL" in done.stdout
    assert "at sample 100 " in done.stdout and f"first difference at t = {float(cells[0]):.17g}:" in done.stdout


# ---------------------------------------------------------------------------------------------
# operations per step, counted
# ---------------------------------------------------------------------------------------------


def test_counted_operations_follow_the_laws_loops(tmp_path):
    counts = {}
    for m in (3, 4, 5):  # sets per input: N = m^4 rules, 4 shared inputs
        centers = list(np.linspace(-3.5, 3.5, m))
        sc = fuzzyftc.load_scenario("paper-case3", {"sim.T": 0.5, "fuzzy.centers": centers})
        mean, largest, samples = operation_counts(sc, tmp_path / f"m{m}")
        assert samples == 51
        counts[m] = mean
        assert largest["exp"] == mean["exp"] == 4 * m  # one exponential per set, once: the basis is shared
        assert mean["sin"] == mean["cos"] == 2 and mean["tanh"] == mean["sqrt"] == 0
    # multiplications: the products of the first three inputs (m + m^2 + m^3), per subsystem the
    # first term of each contraction of w^T theta (m^3 + m^2 + m + 1) and the Euler step of theta
    # (m + N, and 8 for its weights), the memberships (4 per set and input), plus a part that does
    # not depend on m
    def law(m):
        N = m**4
        return (m + m**2 + m**3) + 2 * (m**3 + m**2 + m + 1) + 2 * (m + N + 8) + 4 * 4 * m
    rest = {m: counts[m]["mul"] - law(m) for m in counts}
    assert rest[3] == rest[4] == rest[5] > 0
    # fused multiply-adds: the other terms of w^T theta (N - 1) and the step of theta (N), per subsystem
    fused = {m: counts[m]["fma"] - 2 * (2 * m**4 - 1) for m in counts}
    assert fused[3] == fused[4] == fused[5] >= 0
    additions = {m: counts[m]["add"] - 4 * 4 * m for m in counts}  # 4 per set and input in the memberships
    assert additions[3] == additions[4] == additions[5] > 0


def test_counted_transcendental_calls_follow_the_options(tmp_path):
    sc = fuzzyftc.load_scenario("paper-case1", {"sim.T": 0.5, "controller.robust_term": "tanh",
                                                "controller.theta_radius": 10.0})
    mean, _, _ = operation_counts(sc, tmp_path)
    assert mean["tanh"] == 2  # the robust term of each subsystem
    assert mean["sqrt"] == 2  # ||theta_i|| of the projection, each subsystem


# ---------------------------------------------------------------------------------------------
# refusals
# ---------------------------------------------------------------------------------------------


class ToyData(NamedTuple):
    gain: np.ndarray


def toy_controller(kind, output):
    """A user's controller kind whose law is ``output``."""

    name = kind

    class ToyConfig(ControllerConfig):
        kind: Literal[name] = name  # type: ignore[valid-type]

    class Toy(Controller):
        Config = ToyConfig

        def pack(self, config, scenario, plant):
            return ToyData(np.full(plant.q, 2.0))

        @staticmethod
        def advance(data, weights, states):
            pass

        @staticmethod
        def log(data, states, out):
            pass

    Toy.kind = kind
    Toy.Data = type(f"ToyData_{kind.replace('-', '_')}", (ToyData,), {})
    Toy.output = staticmethod(output)
    return register_controller(Toy(), replace=True)


def power_law(data, stage, h, t, z, uf, yd, states, rates, u, plant):
    for i in range(2):
        u[i] = data.gain[i] * (yd[i, 0] - z[2 * i]) ** 3


def slice_law(data, stage, h, t, z, uf, yd, states, rates, u, plant):
    g = data.gain[0:2]
    u[0] = g[0]


def numpy_law(data, stage, h, t, z, uf, yd, states, rates, u, plant):
    u[0] = np.sum(data.gain)


def list_law(data, stage, h, t, z, uf, yd, states, rates, u, plant):
    gains = [data.gain[i] for i in range(2)]
    u[0] = gains[0]


REFUSALS = {"power": (power_law, "** cannot be translated (write the product)"),
            "slice": (slice_law, "slices cannot be translated (index the elements instead)"),
            "numpy": (numpy_law, "'np' is a module: the module numpy cannot be translated"),
            "list": (list_law, "the expression ListComp cannot be translated")}


@pytest.mark.parametrize("name", list(REFUSALS))
def test_untranslatable_law_is_refused_in_one_line_naming_the_place(name):
    law, what = REFUSALS[name]
    toy_controller(f"toy-{name}", law)
    sc = fuzzyftc.load_scenario("paper-case1", {"controller.kind": f"toy-{name}", "sim.T": 1.0})
    with pytest.raises(ExportError) as info:
        generate(sc)
    message = str(info.value)
    assert "\n" not in message
    assert message.startswith(f"controller 'toy-{name}' cannot be exported to C: {law.__qualname__} "
                              f"(test_export_c.py:")
    line = law.__code__.co_firstlineno + {"power": 2, "slice": 1, "numpy": 1, "list": 1}[name]
    assert f"test_export_c.py:{line}): " in message and message.endswith(what), message


def test_cli_refuses_with_exit_2_and_one_line(tmp_path):
    module = tmp_path / "toy_law.py"
    module.write_text(
        "import numpy as np\nfrom typing import Literal, NamedTuple\n"
        "from fuzzyftc.controllers import Controller, ControllerConfig, register_controller\n"
        "class CubeData(NamedTuple):\n    gain: np.ndarray\n"
        "class CubeConfig(ControllerConfig):\n    kind: Literal['cube'] = 'cube'\n"
        "class Cube(Controller):\n    kind = 'cube'\n    Config = CubeConfig\n    Data = CubeData\n"
        "    def pack(self, config, scenario, plant):\n        return CubeData(np.ones(plant.q))\n"
        "    @staticmethod\n    def output(data, stage, h, t, z, uf, yd, states, rates, u, plant):\n"
        "        u[0] = (yd[0, 0] - z[0]) ** 3\n"
        "    @staticmethod\n    def advance(data, weights, states):\n        pass\n"
        "    @staticmethod\n    def log(data, states, out):\n        pass\n"
        "register_controller(Cube(), replace=True)\n")
    res = runner.invoke(app, ["export-c", "paper-case1", "--out", str(tmp_path / "c"), "--module", str(module),
                              "--set", "controller.kind=cube"])
    assert res.exit_code == EXIT_BAD_INPUT
    lines = [line for line in res.output.strip().splitlines() if line]
    assert len(lines) == 1, res.output
    assert "cannot be exported to C: Cube.output (toy_law.py:16): ** cannot be translated" in lines[0]
    assert not (tmp_path / "c" / "fz_controller.c").exists()


def test_cli_refuses_a_bad_prefix(tmp_path):
    res = runner.invoke(app, ["export-c", "paper-case1", "--out", str(tmp_path), "--prefix", "2x"])
    assert res.exit_code == EXIT_BAD_INPUT and "--prefix '2x'" in res.output


# ---------------------------------------------------------------------------------------------
# the command line, as a user runs it
# ---------------------------------------------------------------------------------------------


def test_cli_writes_the_files_and_prints_the_compile_command(tmp_path):
    out = tmp_path / "c"
    res = runner.invoke(app, ["export-c", "paper-case3", "--out", str(out), "--set", "sim.T=3", "--prefix", "case3"])
    assert res.exit_code == 0, res.output
    for name in ("case3_controller.h", "case3_controller.c", "case3_replay.c", "case3_trajectory.csv"):
        assert (out / name).is_file()
    assert f"cc {COMPILE_FLAGS} case3_controller.c case3_replay.c -lm -o case3_replay" in res.output
    header = (out / "case3_controller.h").read_text()
    assert "void case3_step(case3_state *S, const case3_params *P, const double z[4], double t, double u[2]);" \
        in header
    assert f"cc {COMPILE_FLAGS} case3_controller.c case3_replay.c -lm -o case3_replay" in header
    source = (out / "case3_controller.c").read_text()
    assert re.findall(r"#include <([a-z.]+)>", source) == ["math.h"]  # no other library
    assert not re.search(r"\b(malloc|calloc|free|printf)\b", source)
    assert len((out / "case3_trajectory.csv").read_text().splitlines()) == 302


def test_cli_check_compiles_replays_and_closes_the_loop(tmp_path, monkeypatch):
    monkeypatch.chdir(tmp_path)  # --out relative to where the user is
    res = runner.invoke(app, ["export-c", "paper-case2", "--out", "case2", "--set", "sim.T=3", "--check"])
    assert res.exit_code == 0, res.output
    assert re.search(r"replay: 301 samples replayed: .* PASS", res.output)
    assert re.search(r"closed loop with the simulated plant, 301 samples: .* PASS", res.output.replace("\n", " "))


def test_cli_check_fails_on_a_loop_that_amplifies_rounding_and_says_why(tmp_path, monkeypatch):
    # whether and when the C and the kernel first round apart depends on the machine; what the
    # command does then does not: a closed-loop difference as if the loop had amplified one
    from fuzzyftc.export import closed_loop

    real = closed_loop.closed_loop_check

    def apart(*args, **kwargs):
        return dataclasses.replace(real(*args, **kwargs), max_state_difference=0.5)

    monkeypatch.setattr(closed_loop, "closed_loop_check", apart)
    res = runner.invoke(app, ["export-c", "paper-case1", "--out", str(tmp_path), "--set", "controller.kind=smc",
                              "--set", "sim.T=3", "--check"])
    assert res.exit_code == EXIT_CHECK_FAILED, res.output
    text = res.output.replace("\n", " ")
    assert re.search(r"replay: 301 samples replayed: .* PASS", text)  # every recorded command is reproduced
    assert re.search(r"closed loop with the simulated plant, 301 samples: max \|x_C - x\| = 0.5, .* FAIL", text)
    assert re.search(r"moved by one ulp: max \|dx\| = [0-9.e-]+, beyond 1e-09 from t = 1\.[0-9]+ s", text)
    assert "departs from the simulation by 0.5; the loop amplifies last-bit differences as much by itself" in text


# ---------------------------------------------------------------------------------------------
# the translator keeps Python's semantics where C differs
# ---------------------------------------------------------------------------------------------


def integer_arithmetic(a, b):
    return (a % b) * 1000 + (a // b) * 10 + abs(a) - min(a, b) + max(a, 3) - (a - b) % 4


def float_arithmetic(x, y):
    return min(x, y) - max(x, 0.5) * 2.0 + abs(x) / (1.0 + y * y) + int(x) + (7 // 2) / 4


def loops_and_branches(x, n):
    total = 0.0
    for k in range(n, -1, -2):
        if k % 3 == 0 and not x > 1.0:
            total += k * x
        elif 0 < k <= 4:
            total -= 1.0
        else:
            continue
    while total > 100.0:
        total *= 0.5
    return total


def nan_aware(x, y):
    return min(x, y) + 10.0 * max(y, x)


# a divisor that may be zero is refused (the kernel would raise), so the divisors' signs are promised
@pytest.mark.parametrize("function, types, inputs, bounds", [
    (integer_arithmetic, ["int", "int"], [(a, b) for a in (-7, -1, 0, 5, 12) for b in (2, 5)], [None, (1, 5)]),
    (integer_arithmetic, ["int", "int"], [(a, b) for a in (-7, -1, 0, 5, 12) for b in (-3, -1)], [None, (-3, -1)]),
    (float_arithmetic, ["float", "float"], [(x, y) for x in (-2.7, -0.5, 0.0, 0.3, 4.9) for y in (-1.5, 0.25, 2.0)],
     None),
    (loops_and_branches, ["float", "int"], [(x, n) for x in (-3.0, 0.5, 2.0, 40.0) for n in (0, 5, 9, 30)], None),
    (nan_aware, ["float", "float"], [(math.nan, 1.0), (1.0, math.nan), (2.0, 1.0), (1.0, 1.0), (-0.0, 0.0)], None),
])
def test_translated_function_computes_what_python_computes(function, types, inputs, bounds, tmp_path):
    source = tmp_path / "f.c"
    source.write_text(c_function(function, types, "translated", bounds=bounds))
    library = compile_c([source], tmp_path / "libf.so", [*STRICT, "-shared", "-fPIC"])
    f = ctypes.CDLL(str(library)).translated
    ctype = {"int": ctypes.c_long, "float": ctypes.c_double}
    f.argtypes = [ctype[t] for t in types]
    f.restype = ctypes.c_long if function is integer_arithmetic else ctypes.c_double
    for args in inputs:
        expected, got = function(*args), f(*args)
        assert got == expected or (math.isnan(expected) and math.isnan(got)), (args, got, expected)
        if isinstance(expected, float) and expected == 0:
            assert math.copysign(1, got) == math.copysign(1, expected), args


def test_translator_refuses_python_it_cannot_keep():
    def reads_loop_variable_after_the_loop(n):
        for k in range(n):
            pass
        return k  # noqa: F821

    with pytest.raises(TranslationError, match="loop variable 'k' is read outside its loop"):
        c_function(reads_loop_variable_after_the_loop, ["int"], "f")

    def float_modulo(x):
        return x % 2.0

    with pytest.raises(TranslationError, match="// and % of floats"):
        c_function(float_modulo, ["float"], "f")


def test_export_benchmarks_run_quick(tmp_path, monkeypatch):
    sys.path.insert(0, str(Path(__file__).parent.parent / "benchmarks"))
    import export_c_closed_loop
    import export_c_footprint
    import results_io

    monkeypatch.setattr(results_io, "RESULTS", tmp_path)  # the tests write only to their own folder
    export_c_footprint.main(quick=True)
    export_c_closed_loop.main(quick=True)
    footprint = json.loads((tmp_path / "export_c_footprint_quick.json").read_text())
    assert footprint["rows"]["daffttc, 625 rules"]["operations"]["exp"] == 20
    rows = footprint["rows"]
    assert rows["daffttc, 81 rules"]["state_bytes"] < rows["daffttc, 625 rules"]["state_bytes"]
    closed = json.loads((tmp_path / "export_c_closed_loop_quick.json").read_text())
    assert len(closed["rows"]) == 18 and closed["largest"] <= TOLERANCE  # 1 s: within the default SMC's horizon

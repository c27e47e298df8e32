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
  code computes what Python computes;
- hostile users (issue 21, ``hostile_controllers.py``): names that try to close their comment
  compile to no injected code; integers that overflow wrap as Numba's int64 do, under
  AddressSanitizer and UBSan, or are refused; the output folder is all or nothing and under the
  memory limit; a step beyond the footprint limit is refused; a non-finite measurement gives NaN
  and leaves the state; a user's own controller exports and follows the kernel in closed loop.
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

import numba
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
TOLERANCE = 1e-9  # the issue's bound on the closed-loop difference to the kernel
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


def test_pid_with_the_measured_derivative_reproduces_the_kernel(tmp_path):
    """controller.derivative = "measured" (the study's PID): the option folds into the C, which
    follows the kernel bit for bit over the paper's 20 s with the actuator limit acting."""
    sc = scenario_for("pid", "paper-case3", **{"controller.derivative": "measured", "actuator.limit": 50.0})
    compile_strict(tmp_path, generate(sc))
    check = closed_loop_check(sc, tmp_path / "check")
    assert check.samples == 2001 and check.max_difference == 0.0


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


# ---------------------------------------------------------------------------------------------
# hostile users (issue 21): controllers that try to break the C, outputs that must not half-exist
# ---------------------------------------------------------------------------------------------

HOSTILE = Path(__file__).with_name("hostile_controllers.py").resolve()  # loaded as --module loads it
EXAMPLE_CONTROLLER = (Path(__file__).parent.parent / "examples" / "custom_controller.py").resolve()
SANITIZED = [*STRICT, "-fsanitize=address,undefined", "-fno-sanitize-recover=all"]


@pytest.fixture(scope="module")
def hostile():
    """The hostile module, imported once and the same way `--module` imports it."""
    from fuzzyftc.modules import import_user_module

    return import_user_module(str(HOSTILE))


def export(*args):
    return runner.invoke(app, ["export-c", *map(str, args)])


def one_line(res, code=EXIT_BAD_INPUT):
    assert res.exit_code == code, res.output
    lines = [line for line in res.output.strip().splitlines() if line]
    assert len(lines) == 1 and lines[0].startswith("error: ") and "Traceback" not in res.output, res.output
    return lines[0]


def replay_with_sanitizers(folder: Path):
    """Build the exported controller and replay program with AddressSanitizer and UBSan (any report
    aborts the program) and replay the recorded trajectory."""
    program = compile_c([folder / "fz_controller.c", folder / "fz_replay.c"], folder.parent / "replay-asan", SANITIZED)
    return subprocess.run([str(program), str(folder / "fz_trajectory.csv")], capture_output=True, text=True)


def test_user_strings_cannot_inject_c_or_break_werror(hostile, tmp_path):
    # every string of the controller and the plant tries to close its comment and define
    # fz_injected_<where>, or to break -Werror (/* in a comment, a trigraph, a NUL, a newline)
    out = tmp_path / "c"
    res = export("paper-case1", "--module", HOSTILE, "--out", out, "--set", "controller.kind=hostile-names",
                 "--set", f"plant.name={json.dumps(hostile.HOSTILE_PLANT.name)}",
                 "--set", f"name={json.dumps(hostile.hostile('name'))}", "--set", "sim.T=0.5")
    assert res.exit_code == 0, res.output
    header, source = (out / "fz_controller.h").read_text(), (out / "fz_controller.c").read_text()
    for where in ("name", "description", "config", "plant", "state", "input", "block", "field", "scalar"):
        assert f"fz_injected_{where}" in header + source, where  # the strings are there, as text
    assert "*/ int" not in header + source and "??/" not in header + source
    objects = compile_c([out / "fz_controller.c"], tmp_path / "controller.o", ["-c", *STRICT])
    symbols = subprocess.run(["nm", str(objects)], capture_output=True, text=True, check=True).stdout
    assert "fz_step" in symbols and "injected" not in symbols
    preprocessed = subprocess.run(["cc", "-std=c99", "-E", str(out / "fz_controller.c")], capture_output=True,
                                  text=True, check=True).stdout  # the comments removed: only code is left
    assert "fz_injected" not in preprocessed and "fz_step" in preprocessed
    assert len((out / "fz_trajectory.csv").read_text().splitlines()) == 52  # a header of one line, 51 samples
    done = replay_with_sanitizers(out)
    assert done.returncode == 0 and "51 samples replayed" in done.stdout, done.stdout + done.stderr


def test_hostile_integer_arithmetic_compiles_under_sanitizers_and_matches_numba_in_closed_loop(hostile, tmp_path):
    # a wrapping generator in an int64 state array, abs and - of INT64_MIN, INT64_MIN // -1, int()
    # of floats beyond int64, a constant field whose product wraps: before, abs(INT64_MIN) folded to
    # 9223372036854775808 (no C type holds it: -Werror stopped the build) and the generator's
    # overflow was undefined behaviour (UBSan: "signed integer overflow")
    sc = fuzzyftc.load_scenario("paper-case1", {"controller.kind": "hostile-integers", "sim.T": 3.0})
    files = export_c(sc, tmp_path / "c")
    source = files.source.read_text()
    assert "fz_wrapping_mul(S->controller.seed[0], 6364136223846793005)" in source
    integers = [int(d) for d in re.findall(r"(?<![\w.])\d+(?![\w.])", source)]  # not in floats
    assert max(integers) == 2**63 - 1 and "(-9223372036854775807 - 1)" in source  # no constant beyond int64
    assert "typedef char fz_long_has_64_bits" in source  # a 32-bit long cannot build it
    done = replay_with_sanitizers(files.folder)
    assert done.returncode == 0, done.stdout + done.stderr
    assert "301 samples replayed: max |u - u_recorded| / max(1, |u_recorded|) = 0 at sample 0 " in done.stdout
    check = closed_loop_check(sc, tmp_path / "check")
    assert check.samples == 301 and check.max_difference == 0.0


def lcg(k):
    return k * 6364136223846793005 + 1442695040888963407


def int64_extremes(k):
    smallest = -9223372036854775807 - 1
    return abs(smallest) + (-smallest) // 7 + smallest // -1 + smallest % -1 + abs(k) // 3 - (-k) % 5


def float_to_int(x):
    return int(x * 1e30) * 3 + int(x)


def counted(n):
    k = 0
    while k < 10:
        k += 1
    total = 0
    for i in range(12):
        total += i * 3
    return k * 1000000000000 + total + n // 7


def test_translated_integers_wrap_as_numba_int64_under_sanitizers(tmp_path):
    cases = {
        lcg: ("long", "long", [0, 1, 12345, -7, 2**62, -(2**63), 2**63 - 1]),
        int64_extremes: ("long", "long", [0, 5, -5, 2**63 - 1, -(2**63)]),
        float_to_int: ("long", "double", [0.0, 1e-40, -2.5, 3.7, 1e300, -1e300, math.inf, math.nan]),
        counted: ("long", "long", [0, 3, -3, 2**62]),
    }
    objects, calls = [], []
    for f, (result, argument, inputs) in cases.items():
        source = tmp_path / f"{f.__name__}.c"
        source.write_text(c_function(f, ["float" if argument == "double" else "int"], f.__name__))
        objects.append(source)
        calls += [f'    printf("%ld\\n", {f.__name__}({x!r}{"L" if argument == "long" else ""}));'.replace(
            "-9223372036854775808L", "(-9223372036854775807L - 1)").replace("inf", "INFINITY").replace("nan", "NAN")
            for x in inputs]
    declarations = "".join(f"{r} {f.__name__}({a});\n" for f, (r, a, _) in cases.items())
    main = tmp_path / "main.c"
    main.write_text(f"#include <math.h>\n#include <stdio.h>\n{declarations}int main(void)\n{{\n"
                    + "\n".join(calls) + "\n    return 0;\n}\n")
    program = compile_c([main, *objects], tmp_path / "integers", SANITIZED)
    done = subprocess.run([str(program)], capture_output=True, text=True)
    assert done.returncode == 0, done.stderr
    expected = [numba.njit(f)(x) for f, (_, _, inputs) in cases.items() for x in inputs]
    assert [int(line) for line in done.stdout.split()] == expected
    assert "fz_wrapping" not in (tmp_path / "counted.c").read_text()  # bounded loops: plain C, the same numbers


def uint_of_any(k):
    return numba.uint64(k)


def divides_by_a_loop_variable(k):
    s = 0
    for i in range(3):
        s += k // (i - 1)
    return s


def constant_beyond_int64():
    return 4611686018427387904 * 2


def negated_beyond_int64():
    return -(-9223372036854775807 - 1)  # CPython folds it to 2**63 (a name would not be folded)


def non_ascii(θ):
    return θ * 2.0


def prefix_local(x):
    fz_half = x * 0.5
    return fz_half


@pytest.mark.parametrize("function, types, message", [
    (uint_of_any, ["int"], "numba.uint64 of an integer that may be outside its range"),
    (divides_by_a_loop_variable, ["int"], "integer // by a value that may be zero (between -1 and 1)"),
    (constant_beyond_int64, [], "constant arithmetic that Python folds to 9223372036854775808"),
    (negated_beyond_int64, [], "constant arithmetic that Python folds to 9223372036854775808"),
    (non_ascii, ["float"], "the name 'θ' is not ASCII"),
    (prefix_local, ["float"], "the local name 'fz_half' starts with the prefix of the C names"),
])
def test_translator_refuses_integers_and_names_c_cannot_keep(function, types, message):
    with pytest.raises(TranslationError) as info:
        c_function(function, types, "f")
    assert "\n" not in str(info.value) and message in str(info.value), str(info.value)
    assert f"{function.__qualname__} (test_export_c.py:" in str(info.value)


def test_writing_into_a_narrow_integer_array_is_refused():
    class Narrow(NamedTuple):
        counts: np.ndarray

    def counting_law(data, stage, h, t, z, uf, yd, states, rates, u, plant):
        data.counts[0] = data.counts[0] + 1
        u[0] = 0.0

    controller = toy_controller("toy-narrow", counting_law)
    controller.pack = lambda config, scenario, plant: Narrow(np.zeros(1, np.int32))
    sc = fuzzyftc.load_scenario("paper-case1", {"controller.kind": "toy-narrow", "sim.T": 1.0})
    with pytest.raises(ExportError, match=r"writing into an array of int32 \(the C array is long; make it int64\)"):
        generate(sc)


def test_a_step_beyond_the_footprint_limit_is_refused_with_its_size(tmp_path):
    centers = json.dumps([list(np.linspace(-3.5, 3.5, 30))] * 4)  # 30 sets on 4 inputs: 810,000 rules
    res = export("paper-case1", "--out", tmp_path / "c", "--set", f"fuzzy.centers={centers}",
                 "--set", f"fuzzy.widths={json.dumps([[0.3] * 30] * 4)}", "--set", "sim.T=0.1")
    line = one_line(res)
    assert re.search(r"cannot be exported to C: its step would hold [0-9.]+ MiB \([0-9,]+ bytes of state, "
                     r"[0-9,]+ of parameters\), above the limit of 16 MiB \(fuzzyftc.limits.MAX_EXPORT_BYTES\)", line)
    assert not (tmp_path / "c").exists()


def export_into(out, kind="daffttc", *extra):
    return export("paper-case1", "--out", out, "--set", f"controller.kind={kind}", "--set", "sim.T=0.3", *extra)


@pytest.mark.parametrize("case", ["a file", "a symbolic link to a folder", "a folder of other files"])
def test_export_refuses_an_out_it_cannot_own(tmp_path, case):
    elsewhere = tmp_path / "elsewhere"
    elsewhere.mkdir()
    (elsewhere / "notes.txt").write_text("mine")
    out = tmp_path / "out"
    if case == "a file":
        out.write_text("a file")
    elif case == "a symbolic link to a folder":
        out.symlink_to(elsewhere, target_is_directory=True)
    else:
        out = elsewhere
    line = one_line(export_into(out))
    assert {"a file": "exists and is not a folder", "a symbolic link to a folder": "is a symbolic link",
            "a folder of other files": "holds files fuzzyftc did not write"}[case] in line
    assert sorted(p.name for p in elsewhere.iterdir()) == ["notes.txt"]
    assert (elsewhere / "notes.txt").read_text() == "mine"


def test_export_never_writes_through_a_symlink_in_its_folder(tmp_path):
    out = tmp_path / "c"
    assert export_into(out).exit_code == 0
    victim = tmp_path / "victim.c"
    victim.write_text("int precious;\n")
    (out / "fz_controller.c").unlink()
    (out / "fz_controller.c").symlink_to(victim)
    assert export_into(out).exit_code == 0
    assert victim.read_text() == "int precious;\n"
    assert not (out / "fz_controller.c").is_symlink() and "fz_step" in (out / "fz_controller.c").read_text()


def test_a_failed_or_interrupted_export_leaves_the_previous_one_whole(hostile, tmp_path, monkeypatch):
    out = tmp_path / "c"
    assert export_into(out, "pid").exit_code == 0
    before = {p.name: p.read_bytes() for p in out.iterdir()}
    # the translator accepts the law, Numba does not compile it: before, the new .h and .c were
    # already written beside the old replay program and trajectory when the run failed
    line = one_line(export_into(out, "python-helper", "--module", HOSTILE))
    assert "controller 'python-helper': Numba cannot compile its law: NameError: name 'plain_python_gain'" in line
    assert {p.name: p.read_bytes() for p in out.iterdir()} == before
    from fuzzyftc.export import files

    def interrupted(*args, **kwargs):
        raise KeyboardInterrupt

    monkeypatch.setattr(files, "run_compiled", interrupted)
    assert "keeps its previous contents" in one_line(export_into(out, "smc"), code=130)
    assert {p.name: p.read_bytes() for p in out.iterdir()} == before
    assert sorted(p.name for p in tmp_path.iterdir()) == ["c"]  # no staging folder left behind


def test_export_honours_the_memory_limit_as_run_does(tmp_path, monkeypatch):
    monkeypatch.setenv("FUZZYFTC_MEMORY_LIMIT", "2M")
    args = ["--set", "sim.T=200", "--out"]  # 20,001 samples of the trajectory: 3.5 MB
    run = one_line(runner.invoke(app, ["run", "paper-case1", *args, str(tmp_path / "run")]))
    line = one_line(export("paper-case1", *args, tmp_path / "c"))
    assert "FUZZYFTC_MEMORY_LIMIT" in line and "GiB" in line and "FUZZYFTC_MEMORY_LIMIT" in run
    assert not (tmp_path / "c").exists()


def test_export_prints_a_name_with_markup_as_written(tmp_path):
    res = export("paper-case1", "--out", tmp_path / "c", "--set", 'name="[/x] [bold]b"', "--set", "sim.T=0.1")
    assert res.exit_code == 0, res.output  # a Rich MarkupError traceback before
    assert "controller of [/x] [bold]b as C99" in res.output


@pytest.mark.parametrize("kind", KINDS)
def test_a_non_finite_measurement_gives_nan_and_leaves_the_state(kind, tmp_path):
    # before, computed torque returned finite commands for a NaN measurement, and every kind took
    # the NaN into its states (PID's integral, DAFFTTC's eps_hat and theta) for every later sample
    sc = scenario_for(kind, "paper-case3", **{"sim.T": 1.0})
    generated = generate(sc)
    data, lib = load_step(build_library(generated, tmp_path), "fz")
    step = lib.fz_step
    step.argtypes = [ctypes.c_void_p, ctypes.c_void_p, ctypes.c_void_p, ctypes.c_double, ctypes.c_void_p]
    kernel = run_compiled(compile_scenario(generated.scenario), 1)
    u = np.zeros(2)

    def call(z, t):
        z = np.ascontiguousarray(z, dtype=float)
        step(data.state.ctypes.data, int(data.params[0]), z.ctypes.data, t, u.ctypes.data)
        return u.copy()

    def recorded(k):  # the command the simulation computed, to the replay's tolerance (the fuzzy kinds' exp)
        return np.all(np.abs(call(kernel.z[k], kernel.t[k]) - kernel.u[k]) <= 1e-9 * np.maximum(1, np.abs(kernel.u[k])))

    for k in range(50):  # the recorded commands, sample by sample
        assert recorded(k)
    state = data.state.copy()
    for j in range(4):
        for bad in (math.nan, math.inf, -math.inf):
            z = kernel.z[50].copy()
            z[j] = bad
            assert np.isnan(call(z, kernel.t[50])).all(), (j, bad)
            assert np.array_equal(data.state, state)  # the state is as it was
    assert np.isnan(call(kernel.z[50], math.nan)).all() and np.array_equal(data.state, state)
    for k in range(50, 60):  # and the step goes on as if the bad samples had not happened
        assert recorded(k)


@pytest.mark.parametrize("module, kind", [(HOSTILE, "damped-pd"), (EXAMPLE_CONTROLLER, "adaptive-smc")])
def test_a_user_controller_exports_compiles_and_follows_the_simulation_in_closed_loop(module, kind, tmp_path):
    # a controller of the user's (one of the tests', and the example's): exported through the command
    # line with --module, compiled strictly and with the sanitizers, checked in closed loop
    out = tmp_path / "c"
    res = export("paper-case3", "--module", module, "--out", out, "--set", f"controller.kind={kind}",
                 "--set", "sim.T=10", "--check")
    assert res.exit_code == 0, res.output
    text = res.output.replace("\n", " ")
    assert re.search(r"replay: 1001 samples replayed: .* PASS", text)
    closed = re.search(r"closed loop with the simulated plant, 1001 samples: max \|x_C - x\| = ([0-9.e+-]+), "
                       r"max \|u_C - u\| = ([0-9.e+-]+), max \|u\^f_C - u\^f\| = ([0-9.e+-]+) .*: PASS", text)
    assert closed and max(float(v) for v in closed.groups()) <= TOLERANCE
    compile_c([out / "fz_controller.c"], tmp_path / "strict.o", ["-c", *STRICT])
    done = replay_with_sanitizers(out)
    assert done.returncode == 0 and "PASS" in done.stdout, done.stdout + done.stderr

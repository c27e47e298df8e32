"""Nothing passes silently: each numbered finding of the hostile-user review, reproduced.

1. an error inside the plant is reported (outcome, exit 4, metrics invalid), not a success;
   physical parameters of the built-in plants are validated;
2. outputs are atomic: an interrupted run or reproduce leaves the previous output, a symbolic
   link is never written through, a bad --out is refused before simulating;
3. work and memory are capped with messages; a compiled run honours Ctrl-C;
4. every bad input is a one-line error (exit 2), and the expression compiler counts its stack;
5. custom plants are checked at register_plant and load under private names; a user's law that
   Numba cannot compile is one line;
6. metrics are null where undefined;
7. the README's test command installs what the tests need.
"""

import json
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest
from typer.testing import CliRunner

import fuzzyftc
from fuzzyftc.cli import EXIT_BAD_INPUT, EXIT_INTERRUPTED, EXIT_PLANT_ERROR, app
from fuzzyftc.faults.expressions import ExpressionError, compile_expression

ROOT = Path(__file__).parent.parent
runner = CliRunner()


def invoke(*args):
    return runner.invoke(app, [str(a) for a in args])


def one_line_error(res, *fragments, code=EXIT_BAD_INPUT):
    assert res.exit_code == code, res.output
    assert "Traceback" not in res.output
    # bad input fails before anything is printed; a failed run prints its summary first
    message = res.output.strip() if code == EXIT_BAD_INPUT else res.output.strip().split("error:", 1)[-1]
    assert code != EXIT_BAD_INPUT or message.startswith("error:"), message
    for fragment in fragments:
        assert fragment in message, (fragment, message)


# ---------------------------------------------------------------------------------------------
# 1. plant errors
# ---------------------------------------------------------------------------------------------

DIVIDING_PLANT = '''
import fuzzyftc

@fuzzyftc.plant_dynamics(cache=False)
def dividing(t, x, u, params, out):
    out[0] = u[0] / params[0] - x[0]

fuzzyftc.register_plant(fuzzyftc.Plant(name="dividing", orders=(2,), dynamics=dividing, defaults={"c": 1.0},
                                       x0=(0.1, 0.0)), replace=True)
'''


@pytest.fixture()
def dividing_module(tmp_path):
    path = tmp_path / "dividing_plant.py"
    path.write_text(DIVIDING_PLANT)
    return path


def test_1_plant_error_stops_the_run_and_is_reported(tmp_path, dividing_module):
    """A plant that divides by a parameter set to 0: the compiled callback cannot pass the
    ZeroDivisionError on; the loop sees the output it did not write and stops the run."""
    out = tmp_path / "o"
    res = invoke("run", "paper-case1", "--module", dividing_module, "--out", out, "--set", "plant.name=dividing",
                 "--set", "plant.params.c=0.0", "--set", "fuzzy.states=['x11', 'x12']", "--set", "sim.T=1")
    one_line_error(res, "plant 'dividing'", "failed at t = 0 s", "out[0]", "unwritten", code=EXIT_PLANT_ERROR)
    metrics = json.loads((out / "metrics.json").read_text())
    assert metrics["outcome"] == "plant_error" and metrics["valid"] is False and metrics["bounded"] is False
    assert "unwritten" in metrics["failure"]
    assert metrics["samples"] == 0 and metrics["outputs"]["y1"]["rmse"] is None


def test_1_a_plant_that_raises_prints_only_the_clean_error(tmp_path, dividing_module):
    """Before, Numba's "Exception ignored in: '<numba.core.cpu.CPUContext>'" and its traceback came
    on stderr before the one-line error; now stderr is that line, and it names the exception."""
    res = subprocess.run([str(Path(sys.executable).parent / "fuzzyftc"), "run", "paper-case1", "--module", str(dividing_module),
                          "--out", str(tmp_path / "o"), "--set", "plant.name=dividing", "--set", "plant.params.c=0.0",
                          "--set", "fuzzy.states=['x11', 'x12']", "--set", "sim.T=1"],
                         capture_output=True, text=True, timeout=600)
    assert res.returncode == EXIT_PLANT_ERROR, res.stderr
    assert res.stderr.strip().splitlines() == [
        "error: paper-case1: plant 'dividing': its dynamics function failed at t = 0 s (RK4 stage 0): it raised "
        f"ZeroDivisionError: division by zero, leaving out[0] (the rate of x12) unwritten; outputs written up to "
        f"then in {tmp_path / 'o'}, marked invalid"
    ]
    failure = json.loads((tmp_path / "o" / "metrics.json").read_text())["failure"]
    assert "raised ZeroDivisionError: division by zero" in failure


def test_1_plant_error_in_the_python_api():
    namespace = {}
    exec(DIVIDING_PLANT, namespace)
    sc = fuzzyftc.load_scenario("paper-case1", {"plant.name": "dividing", "plant.params.c": 0.0,
                                                "fuzzy.states": ["x11", "x12"], "sim.T": 1.0})
    for result in (fuzzyftc.simulate(sc), fuzzyftc.simulate_batch([sc], keep="metrics")[0]):
        assert result.outcome == "plant_error" and not result.metrics()["valid"]
    fine = fuzzyftc.simulate(sc.replace({"plant.params.c": 2.0}))
    assert fine.outcome == "completed" and fine.metrics()["valid"]


@pytest.mark.parametrize("key", ["j1", "j2", "m1", "m2", "r"])
def test_1_physical_parameters_are_validated(tmp_path, key):
    res = invoke("run", "paper-case3", "--set", f"plant.params.{key}=0.0", "--out", tmp_path / "o")
    one_line_error(res, f"plant.params.{key}", "> 0")
    res = invoke("run", "paper-case3", "--set", "plant.params.k=-1.0", "--out", tmp_path / "o")
    one_line_error(res, "plant.params.k", ">= 0")


# ---------------------------------------------------------------------------------------------
# 2. atomic outputs
# ---------------------------------------------------------------------------------------------

# Ctrl-C as in a terminal: a test runner's worker process (pytest-xdist) may start its children with
# SIGINT ignored, which Python then keeps, as a shell's background jobs do
FUZZYFTC = [sys.executable, "-c", "import signal; signal.signal(signal.SIGINT, signal.default_int_handler); "
            "from fuzzyftc.cli import main; print('ready', flush=True); main()"]


def snapshot(folder: Path) -> dict:
    return {p.relative_to(folder).as_posix(): p.read_bytes() for p in sorted(folder.rglob("*")) if p.is_file()}


def interrupt_when(process, condition, timeout=120):
    assert process.stdout.readline().strip() == "ready"
    deadline = time.monotonic() + timeout
    while not condition():
        assert process.poll() is None, process.communicate()
        assert time.monotonic() < deadline, "the condition was never met"
        time.sleep(0.02)
    process.send_signal(signal.SIGINT)
    sent = time.monotonic()
    _, stderr = process.communicate(timeout=60)
    return process.returncode, stderr, time.monotonic() - sent


def test_2_interrupted_run_leaves_the_previous_output(tmp_path):
    out = tmp_path / "run"
    assert invoke("run", "paper-case3", "--set", "sim.T=1", "--out", out).exit_code == 0
    before = snapshot(out)
    # a long trajectory, interrupted while its files are being written
    process = subprocess.Popen(FUZZYFTC + ["run", "paper-case3", "--set", "sim.T=3000", "--out", str(out)],
                               stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    code, stderr, _ = interrupt_when(process, lambda: any(p.name.startswith(".run.partial-") for p in tmp_path.iterdir()))
    assert code == EXIT_INTERRUPTED, stderr
    assert "interrupted" in stderr and "Traceback" not in stderr
    assert snapshot(out) == before  # not a byte changed
    assert [p.name for p in tmp_path.iterdir()] == ["run"]  # no partial folder left behind


def test_2_interrupted_reproduce_leaves_the_previous_report(tmp_path):
    out = tmp_path / "repro"
    res = subprocess.run(FUZZYFTC + ["reproduce", "--out", str(out), "--no-sweep"], capture_output=True, text=True,
                         timeout=600)
    assert res.returncode == 0, res.stderr
    before = snapshot(out)
    assert {"report.html", "summary.json", "paper-case3/figure.png"} <= set(before)
    process = subprocess.Popen(FUZZYFTC + ["reproduce", "--out", str(out), "--no-sweep"], stdout=subprocess.PIPE,
                               stderr=subprocess.PIPE, text=True)
    staging = lambda: [p for p in tmp_path.iterdir() if p.name.startswith(".repro.partial-")]  # noqa: E731
    code, stderr, _ = interrupt_when(process, lambda: any((p / "paper-case1").exists() for p in staging()))
    assert code == EXIT_INTERRUPTED, stderr
    assert snapshot(out) == before
    assert not staging()


def test_2_symbolic_links_are_never_written_through(tmp_path):
    out = tmp_path / "run"
    assert invoke("run", "paper-case1", "--set", "sim.T=1", "--out", out).exit_code == 0
    victim = tmp_path / "precious.csv"
    victim.write_text("do not overwrite\n")
    (out / "trajectory.csv").unlink()
    (out / "trajectory.csv").symlink_to(victim)
    assert invoke("run", "paper-case1", "--set", "sim.T=1", "--out", out).exit_code == 0
    assert victim.read_text() == "do not overwrite\n"
    assert not (out / "trajectory.csv").is_symlink() and (out / "trajectory.csv").stat().st_size > 1000
    link = tmp_path / "link"
    link.symlink_to(out, target_is_directory=True)
    one_line_error(invoke("run", "paper-case1", "--set", "sim.T=1", "--out", link), "symbolic link")


def test_2_bad_out_is_refused_before_simulating(tmp_path, monkeypatch):
    import fuzzyftc.simulation as simulation

    def must_not_run(*args, **kwargs):
        raise AssertionError("simulated before checking --out")

    monkeypatch.setattr(simulation, "simulate", must_not_run)
    afile = tmp_path / "afile"
    afile.write_text("x")
    foreign = tmp_path / "foreign"
    foreign.mkdir()
    (foreign / "thesis.tex").write_text("mine")
    for target, fragment in ((afile, "not a folder"), (afile / "sub", "is a file"), ("/proc/x", "cannot create"),
                             (foreign, "did not write")):
        one_line_error(invoke("run", "paper-case1", "--out", target), "--out", fragment)
    assert (foreign / "thesis.tex").read_text() == "mine"


# ---------------------------------------------------------------------------------------------
# 3. limits on work and memory
# ---------------------------------------------------------------------------------------------

@pytest.mark.parametrize("overrides, fragments", [
    (["sim.T=1e9"], ["sim.T / sim.dt", "steps", "at most 100,000,000"]),
    (["sim.dt=1e-12"], ["sim.T / sim.dt", "at most"]),
    (["sim.mode=sampled", "sim.substeps=1000000000"], ["sim.substeps", "10,000"]),
    ([f"fuzzy.centers={list(range(100))}", "fuzzy.widths=1.0"], ["100 x 100 x 100 x 100", "rules", "at most"]),
], ids=["T-1e9", "dt-1e-12", "substeps-1e9", "100-sets-on-4-inputs"])
def test_3_work_is_capped_with_a_message(tmp_path, overrides, fragments):
    args = [a for o in overrides for a in ("--set", o)]
    one_line_error(invoke("run", "paper-case3", *args, "--out", tmp_path / "o"), *fragments)


def test_3_memory_is_estimated_before_allocating(tmp_path, monkeypatch):
    monkeypatch.setenv("FUZZYFTC_MEMORY_LIMIT", "50M")
    res = invoke("run", "paper-case3", "--set", "sim.T=20000", "--out", tmp_path / "o")
    one_line_error(res, "would allocate", "trajectory logs", "--no-trajectory", 'keep="metrics"')
    with pytest.raises(fuzzyftc.ScenarioError, match="limit"):
        fuzzyftc.simulate(fuzzyftc.load_scenario("paper-case3", {"sim.T": 20000.0}))
    # metrics only: the way out the message names
    res = invoke("run", "paper-case3", "--set", "sim.T=20000", "--set", "disturbance.kind=none",
                 "--no-trajectory", "--out", tmp_path / "m")
    assert res.exit_code in (0, 3), res.output
    assert sorted(p.name for p in (tmp_path / "m").iterdir()) == [".fuzzyftc-output", "metrics.json", "scenario.toml"]


def test_3_a_compiled_run_honours_ctrl_c(tmp_path):
    # a run of ~10 s of compiled loop; Ctrl-C must end it long before. The loop is compiled first
    # (a shorter run), so that the signal reaches the loop, not the compiler of a fresh clone
    assert invoke("run", "paper-case1", "--set", "controller.kind=pid", "--set", "sim.T=1", "--set",
                  "disturbance.kind=none", "--no-trajectory", "--out", tmp_path / "warm").exit_code == 0
    process = subprocess.Popen(FUZZYFTC + ["run", "paper-case1", "--set", "controller.kind=pid", "--set", "sim.T=200000",
                                           "--set", "disturbance.kind=none", "--no-trajectory", "--out", str(tmp_path / "o")],
                               stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    started = time.monotonic()
    code, stderr, latency = interrupt_when(process, lambda: time.monotonic() - started > 3.0)
    assert code == EXIT_INTERRUPTED, stderr
    assert latency < 5.0, latency  # within about a second on a quiet machine; the CI box is shared
    print(f"Ctrl-C to exit: {latency:.2f} s")
    assert not (tmp_path / "o").exists()


# ---------------------------------------------------------------------------------------------
# 4. one-line errors for every bad input
# ---------------------------------------------------------------------------------------------

def test_4_a_file_that_is_not_utf8(tmp_path):
    path = tmp_path / "latin1.toml"
    path.write_bytes('name = "caf\xe9"\n'.encode("latin-1"))
    one_line_error(invoke("run", path, "--out", tmp_path / "o"), "not UTF-8", "0xe9")
    with pytest.raises(fuzzyftc.ScenarioError):
        fuzzyftc.load_scenario(path)


@pytest.mark.parametrize("key", ["sim.T", "seed", "controller.gamma", "faults.0.value", "plant.params.m1",
                                 "filter.order", "sim.substeps", "reference.amplitude"])
def test_4_a_400_digit_integer_anywhere(tmp_path, key):
    res = invoke("run", "paper-case3", "--set", f"{key}=1{'0' * 400}", "--out", tmp_path / "o")
    one_line_error(res, key.split(".")[-1])
    assert len(res.output.strip().splitlines()) == 1 and len(res.output) < 400


def test_4_a_name_with_rich_markup_is_printed_as_written(tmp_path):
    """`[/x]` in the scenario's name was read as Rich markup: a MarkupError traceback after the run."""
    res = invoke("run", "paper-case1", "--set", 'name="[/x] [bold]b"', "--set", "sim.T=0.1", "--out", tmp_path / "o")
    assert res.exit_code == 0, res.output
    assert "[/x] [bold]b: metrics" in res.output


def test_4_arrays_nested_2000_deep(tmp_path):
    deep = "[" * 2000 + "1" + "]" * 2000
    path = tmp_path / "deep.toml"
    path.write_text(f"[plant]\nx0 = {deep}\n")
    one_line_error(invoke("run", path, "--out", tmp_path / "o"), "nested")
    one_line_error(invoke("run", "paper-case3", "--set", f"plant.x0={deep}", "--out", tmp_path / "o"), "nested")
    shallow = "[" * 40 + "1" + "]" * 40
    one_line_error(invoke("run", "paper-case3", "--set", f"plant.x0={shallow}", "--out", tmp_path / "o"), "nested")


def test_4_a_100000_character_expression(tmp_path):
    res = invoke("run", "paper-case3", "--set", f"faults.2.ubar={'x11+' * 25000}1", "--out", tmp_path / "o")
    one_line_error(res, "faults[2].ubar", "100,001 characters", "at most 10,000")
    assert len(res.output) < 500


@pytest.mark.parametrize("key", ["faults.¹.value", "faults.٣.value", "faults.-1.value", "sim..T", "sim.T x"])
def test_4_keys_that_are_not_keys(tmp_path, key):
    one_line_error(invoke("run", "paper-case3", "--set", f"{key}=1", "--out", tmp_path / "o"), "--set")


def test_4_the_expression_stack_is_counted_not_the_tree_depth():
    names = {"x11": 1}
    flat = compile_expression(" + ".join(["x11"] * 34), names)
    assert flat([0.0, 1.0]) == 34.0  # a left-leaning sum needs a stack of two
    deep = compile_expression("+".join(["x11"] * 200), names)
    assert deep([0.0, 0.5]) == 100.0
    nested = "x11*" * 30 + "1"
    assert compile_expression(nested, names)([0.0, 1.0]) == 1.0
    with pytest.raises(ExpressionError, match="stack deeper than 64|nesting this deep"):
        compile_expression("(x11 + " * 70 + "x11" + ")" * 70, names)  # right-nested: 71 operands held


def test_4_program_call_checks_its_variables():
    program = compile_expression("x11 + t", {"t": 0, "x11": 3})
    with pytest.raises(ExpressionError, match="reads variable 3, but 2 variables"):
        program([0.0, 1.0])
    assert program([1.0, 0.0, 0.0, 2.0]) == 3.0


def test_4_one_boundary_for_every_input_error(tmp_path):
    assert issubclass(fuzzyftc.ScenarioError, ValueError)
    for call in (lambda: fuzzyftc.load_scenario(tmp_path / "missing.toml"),
                 lambda: fuzzyftc.load_scenario(3),
                 lambda: fuzzyftc.load_scenario("paper-case1", {"sim.T": "long"}),
                 lambda: fuzzyftc.load_scenario("paper-case1", ["sim.T"]),
                 lambda: fuzzyftc.load_scenario("paper-case1", "sim.T=3"),
                 lambda: fuzzyftc.simulate(None),
                 lambda: fuzzyftc.simulate("paper-case1"),
                 lambda: fuzzyftc.simulate_batch([None]),
                 lambda: fuzzyftc.simulate_batch([], workers=0),
                 lambda: fuzzyftc.simulate_batch([], keep="all"),
                 lambda: fuzzyftc.simulate_batch([], decimate=0, keep="decimated")):
        with pytest.raises(fuzzyftc.ScenarioError) as info:
            call()
        assert "\n" not in str(info.value)


def test_4_validated_scenarios_cannot_be_mutated():
    sc = fuzzyftc.load_scenario("paper-case3")
    for attempt in (lambda: setattr(sc.sim, "T", -1.0), lambda: setattr(sc.controller, "gamma", 0.0),
                    lambda: setattr(sc, "seed", -1), lambda: sc.plant.x0.append(1.0),
                    lambda: sc.plant.params.update(j1=0.0), lambda: sc.faults.append(sc.faults[0]),
                    lambda: sc.fuzzy.centers[0].__setitem__(0, 9.0)):
        with pytest.raises((TypeError, ValueError)):
            attempt()
    assert sc == fuzzyftc.load_scenario("paper-case3")
    changed = sc.replace({"sim.T": 2.0})
    assert changed.sim.T == 2.0 and sc.sim.T == 20.0
    with pytest.raises(fuzzyftc.ScenarioError, match="sim.T"):
        sc.replace({"sim.T": -2.0})


# ---------------------------------------------------------------------------------------------
# 5. custom plants
# ---------------------------------------------------------------------------------------------

PLANTS = {
    "wrong-signature": ("def f(t, x, u, out):\n    out[0] = 1.0\n", r"signature f\(t, x, u, params, out\)"),
    "not-compilable": ("def f(t, x, u, params, out):\n    out[0] = undefined_name\n", "do not compile with Numba"),
    "return-not-out": ("def f(t, x, u, params, out):\n    return -x[0]\n", "return"),
    "out-of-bounds": ("def f(t, x, u, params, out):\n    out[0] = 1.0\n    out[5] = 2.0\n", "out of range"),
    "unwritten": ("def f(t, x, u, params, out):\n    if x[0] > 5:\n        out[0] = 1.0\n", "unwritten"),
}


@pytest.mark.parametrize("case", sorted(PLANTS))
def test_5_custom_plants_are_checked_at_register_plant(case):
    source, fragment = PLANTS[case]
    namespace = {}
    exec(source, namespace)
    dynamics = fuzzyftc.plant_dynamics(namespace["f"], cache=False)
    with pytest.raises(ValueError, match=fragment) as info:
        fuzzyftc.register_plant(fuzzyftc.Plant(f"test-{case}", (2,), dynamics), replace=True)
    assert "\n" not in str(info.value) and len(str(info.value)) < 400
    assert f"test-{case}" not in fuzzyftc.plant_names()


def test_5_an_undecorated_function_is_accepted():
    def f(t, x, u, params, out):
        out[0] = -x[0] + u[0]

    plant = fuzzyftc.register_plant(fuzzyftc.Plant("test-undecorated", (2,), f), replace=True)
    result = fuzzyftc.simulate(fuzzyftc.scenarios.validate_scenario({"plant": {"name": plant.name, "x0": [0.1, 0.0]},
                                                           "controller": {"kind": "pid"}, "sim": {"T": 1.0}}))
    assert result.outcome == "completed"


def test_5_plant_modules_load_under_private_names(tmp_path):
    module = tmp_path / "json.py"  # named like a standard module
    module.write_text(DIVIDING_PLANT)
    out = tmp_path / "o"
    res = invoke("run", "paper-case1", "--module", module, "--set", "plant.name=dividing",
                 "--set", "fuzzy.states=['x11', 'x12']", "--set", "sim.T=0.5", "--out", out)
    assert res.exit_code == 0, res.output
    assert json.loads((out / "metrics.json").read_text())["outcome"] == "completed"  # the real json wrote it
    assert Path(sys.modules["json"].__file__).parent.name == "json"  # the standard package, not json.py


def test_5_a_module_that_exits_or_raises_is_one_line(tmp_path):
    exits = tmp_path / "exits.py"
    exits.write_text("import sys\nsys.exit(3)\n")
    one_line_error(invoke("run", "paper-case1", "--module", exits, "--out", tmp_path / "o"), "sys.exit(3)")
    raises = tmp_path / "raises.py"
    raises.write_text("raise RuntimeError('no plant today\\nsecond line')\n")
    one_line_error(invoke("run", "paper-case1", "--module", raises, "--out", tmp_path / "o"),
                   "RuntimeError: no plant today")



@pytest.mark.parametrize("command", [
    ("campaign", "run", "examples/campaign.toml"),
    ("tune", "examples/tune_pd_lqr.toml"),
    ("study", "studies/default.toml"),
])
def test_5_every_command_reports_a_module_that_exits_or_raises_in_one_line(tmp_path, command):
    """The campaign, tuning and study commands import the user's modules as `run` does (they let
    a module's sys.exit end the process silently with its own code before)."""
    root = Path(__file__).parent.parent
    command = (*command[:-1], root / command[-1])
    exits = tmp_path / "exits.py"
    exits.write_text("import sys\nsys.exit(3)\n")
    one_line_error(invoke(*command, "--module", exits, "--out", tmp_path / "o"), "sys.exit(3)")
    raises = tmp_path / "raises.py"
    raises.write_text("raise RuntimeError('no plant today\\nsecond line')\n")
    one_line_error(invoke(*command, "--module", raises, "--out", tmp_path / "o"), "RuntimeError: no plant today")


UNCOMPILABLE_CONTROLLER = '''
from typing import Literal, NamedTuple
import numpy as np
from fuzzyftc.controllers import Controller, ControllerConfig, register_controller

class TypoConfig(ControllerConfig):
    kind: Literal["typo"] = "typo"

class TypoData(NamedTuple):
    gain: np.ndarray

class Typo(Controller):
    kind = "typo"
    Config = TypoConfig
    Data = TypoData
    def pack(self, config, scenario, plant):
        return TypoData(np.ones(plant.q))
    @staticmethod
    def output(data, stage, h, t, z, uf, yd, states, rates, u, plant):
        u[0] = data.gain.no_such_attribute
    @staticmethod
    def advance(data, weights, states):
        pass
    @staticmethod
    def log(data, states, out):
        pass

register_controller(Typo(), replace=True)
'''


@pytest.mark.parametrize("metrics_only", [False, True])
def test_5_a_controller_numba_cannot_compile_is_one_line(tmp_path, metrics_only):
    """Numba's typing error in a user's law was a traceback from the run's thread, then a
    RuntimeError traceback (exit 1): one line naming the controller, what and where, exit 2."""
    module = tmp_path / "typo_law.py"
    module.write_text(UNCOMPILABLE_CONTROLLER)
    out = tmp_path / "o"
    res = invoke("run", "paper-case1", "--module", module, "--set", "controller.kind=typo", "--set", "sim.T=0.5",
                 "--out", out, *(["--no-trajectory"] if metrics_only else []))
    one_line_error(res, "controller 'typo': Numba cannot compile its law: Unknown attribute 'no_such_attribute'",
                   "(typo_law.py, line 20)")
    assert len(res.output.strip().splitlines()) == 1 and not out.exists()

# ---------------------------------------------------------------------------------------------
# 6. metrics null where undefined
# ---------------------------------------------------------------------------------------------

def test_6_a_fault_after_the_horizon_recovers_nothing():
    m = fuzzyftc.simulate(fuzzyftc.load_scenario("paper-case3", {"sim.T": 3.0})).metrics()
    for output in m["outputs"].values():
        assert output["recovered"] is None and output["recovery_time"] is None
        assert output["peak_after_fault"] is None and output["rmse_after_fault"] is None
    assert m["inputs"]["u1"]["u_peak_after_fault"] is None


def test_6_zero_valid_samples_give_nulls(dividing_module):
    namespace = {}
    exec(DIVIDING_PLANT, namespace)
    sc = fuzzyftc.load_scenario("paper-case1", {"plant.name": "dividing", "plant.params.c": 0.0,
                                                "fuzzy.states": ["x11", "x12"], "sim.T": 1.0})
    m = fuzzyftc.simulate(sc).metrics()
    assert m["samples"] == 0
    for group in ("outputs", "inputs"):
        for values in m[group].values():
            assert all(v is None for v in values.values()), values
    json.dumps(m)  # JSON-ready: None, not nan


# ---------------------------------------------------------------------------------------------
# 7. the README's test command
# ---------------------------------------------------------------------------------------------

def test_7_readme_test_command_sets_up_what_the_tests_need(tmp_path):
    readme = (ROOT / "README.md").read_text()
    assert "bash scripts/test.sh" in readme
    assert "bash scripts/test.sh" in (ROOT / ".ci" / "run").read_text()
    script = (ROOT / "scripts" / "test.sh").read_text()
    assert "scripts/system-packages.sh" in script and "pytest" in script and "pip install" in script
    # with no chromium at its place, system-packages.sh installs Debian's; with one, it does nothing
    bin_dir = tmp_path / "bin"
    bin_dir.mkdir()
    log = tmp_path / "calls"
    for tool in ("apt-get", "sudo"):
        (bin_dir / tool).write_text(f"#!/bin/sh\necho {tool} \"$@\" >> {log}\n")
        (bin_dir / tool).chmod(0o755)
    (bin_dir / "id").symlink_to("/usr/bin/id")
    env = {"PATH": str(bin_dir), "HOME": str(tmp_path), "CHROMIUM_PATH": str(bin_dir / "chromium")}
    subprocess.run(["/bin/bash", str(ROOT / "scripts" / "system-packages.sh")], env=env, check=True,
                   capture_output=True)
    calls = log.read_text()
    assert "install" in calls and "chromium" in calls
    (bin_dir / "chromium").write_text("#!/bin/sh\n")
    (bin_dir / "chromium").chmod(0o755)
    log.unlink()
    subprocess.run(["/bin/bash", str(ROOT / "scripts" / "system-packages.sh")], env=env, check=True)
    assert not log.exists()

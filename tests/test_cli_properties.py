"""Property-based (Hypothesis): whatever scenario file, overrides and expressions a user gives, the
CLI exits 0 (ran), 2 (bad input, one line) or 3 (diverged), never shows a traceback, and leaves its
output folder either complete or absent, never half-written.

The generated inputs mix valid values (so that many examples do run) with the hostile ones the
reliability review found: wrong types, huge and non-finite numbers, unicode digits and letters,
deep nesting, unknown keys, broken TOML, bytes that are not UTF-8, and expressions built from the
whitelist's tokens and from everything outside it.
"""

import string

import tomli_w
from hypothesis import HealthCheck, event, given, settings
from hypothesis import strategies as st
from typer.testing import CliRunner

from fuzzyftc.cli import app
from fuzzyftc.outputs import FILES, MARKER

runner = CliRunner()

JUNK = st.one_of(
    st.text(max_size=12), st.integers(min_value=-(10**30), max_value=10**30), st.just(10**400),
    st.floats(allow_nan=False, allow_infinity=False), st.booleans(), st.just([]),
    st.lists(st.integers(), max_size=3), st.just([[[[1]]]]), st.just({"a": 1}),
)
SMALL = st.sampled_from([0.0, 0.5, 1.0, 2.0, 3.0, -1.0, 0.01, 1e-6])

TOKENS = ["t", "x11", "x12", "x21", "x22", "u1", "u2", "x[0]", "u[1]", "x[9]", "1", "0.5", "pi", "e",
          "+", "-", "*", "/", "**", "(", ")", ",", "sin(", "cos(", "tanh(", "exp(", "log(", "sqrt(",
          "abs(", "min(", "max(", "atan2(", "step(", "__import__", "os", ".", "system", "lambda", ":",
          "[", "]", "'", "\"", "__class__", "open(", "eval(", "1e308", "1e309", "¹", "٣", " ", "if",
          "else", "x11 if t else x12", "and", "not", "==", "<", ";"]
EXPRESSIONS = st.one_of(
    st.lists(st.sampled_from(TOKENS), min_size=1, max_size=12).map("".join),
    st.lists(st.sampled_from(TOKENS), min_size=1, max_size=8).map(" ".join),
    st.text(alphabet=string.printable, max_size=30),
)

FAULT = st.fixed_dictionaries({
    "kind": st.one_of(st.sampled_from(["bias", "drift", "loss_of_accuracy", "loss_of_effectiveness", "generic",
                                       "stuck", "total_loss", "lock_in_place"]), JUNK),
    "target": st.one_of(st.sampled_from(["u1", "u2", "all"]), JUNK),
    "start": st.one_of(st.sampled_from([0.0, 0.02, 5.0]), JUNK),
}, optional={
    "value": st.one_of(SMALL, JUNK), "rate": st.one_of(SMALL, JUNK), "rho": st.one_of(EXPRESSIONS, SMALL),
    "ubar": st.one_of(EXPRESSIONS, SMALL), "end": st.one_of(SMALL, JUNK), "colour": JUNK,
})

SECTIONS = st.fixed_dictionaries({}, optional={
    "seed": st.one_of(st.integers(min_value=0, max_value=5), JUNK),
    "plant": st.fixed_dictionaries({}, optional={
        "name": st.one_of(st.sampled_from(["two-pendulums", "single-pendulum", "double-integrator"]), JUNK),
        "x0": st.one_of(st.lists(st.one_of(SMALL, EXPRESSIONS), max_size=5), JUNK),
        "params": st.dictionaries(st.sampled_from(["m1", "j1", "k", "r", "spring_form", "mass"]),
                                  st.one_of(SMALL, JUNK), max_size=2)}),
    "controller": st.fixed_dictionaries({}, optional={
        "kind": st.one_of(st.sampled_from(["daffttc", "adaptive-fuzzy", "pid", "smc", "computed-torque"]), JUNK),
        "gamma": st.one_of(SMALL, JUNK), "kp": st.one_of(SMALL, JUNK), "K": st.one_of(st.just([1.0, 2.0]), JUNK),
        "Q": st.one_of(SMALL, JUNK), "leakage": st.one_of(st.sampled_from(["none", "sigma", "e"]), JUNK),
        "robust_term": st.one_of(st.sampled_from(["sign", "sat", "tanh"]), JUNK)}),
    "fuzzy": st.fixed_dictionaries({}, optional={
        "centers": st.one_of(st.just([-1.0, 0.0, 1.0]), st.lists(SMALL, max_size=4), JUNK),
        "widths": st.one_of(SMALL, JUNK), "inputs": st.one_of(st.sampled_from(["state", "state+filtered"]), JUNK)}),
    "actuator": st.fixed_dictionaries({}, optional={"limit": st.one_of(SMALL, st.just([5.0, 6.0]), JUNK)}),
    "disturbance": st.fixed_dictionaries({}, optional={"kind": st.one_of(st.sampled_from(["none", "gaussian"]), JUNK),
                                                       "variance": st.one_of(SMALL, JUNK)}),
    "measurement_noise": st.fixed_dictionaries({}, optional={"variance": st.one_of(SMALL, JUNK)}),
    "sim": st.fixed_dictionaries({}, optional={
        "mode": st.one_of(st.sampled_from(["continuous", "sampled"]), JUNK),
        "substeps": st.one_of(st.integers(min_value=1, max_value=3), JUNK),
        "divergence_bound": st.one_of(st.sampled_from([0.6, 1e3]), JUNK)}),
    "faults": st.lists(FAULT, max_size=3),
    "sensor_faults": st.lists(st.fixed_dictionaries({
        "kind": st.one_of(st.sampled_from(["bias", "drift", "gain", "noise", "stuck"]), JUNK),
        "target": st.one_of(st.sampled_from(["x11", "x22", "all"]), JUNK),
        "start": st.one_of(st.sampled_from([0.0, 0.02]), JUNK),
        "value": st.one_of(SMALL, JUNK)}), max_size=2),
    "metrics": st.fixed_dictionaries({}, optional={"band": st.one_of(SMALL, JUNK)}),
    "surprise": JUNK,
})

KEYS = st.one_of(
    st.sampled_from(["sim.T", "sim.dt", "controller.kind", "controller.gamma", "faults.0.value", "faults.1.rho",
                     "faults.9.start", "plant.params.j1", "plant.name", "fuzzy.widths", "actuator.limit", "seed",
                     "controller.kp", "sensor_faults.0.value", "faults.¹.value", "sim..T", "=", "a b"]),
    st.text(alphabet=string.ascii_letters + string.digits + "._¹٣é", min_size=1, max_size=15),
)
OVERRIDE_VALUES = st.one_of(
    st.sampled_from(["0.1", "0.05", "2", "-1", "nan", "inf", "1" + "0" * 400, "[1, 2]", "'x'", "pid", "smc",
                     "[[[[[1]]]]]", "{a = 1}", "true", "\"__import__('os')\"", "[" * 50 + "]" * 50]),
    EXPRESSIONS.map(lambda e: '"' + e.replace("\\", "").replace('"', "") + '"'),
)
OVERRIDES = st.lists(st.tuples(KEYS, OVERRIDE_VALUES).map(lambda kv: f"{kv[0]}={kv[1]}"), max_size=4)


def _file_bytes(sections: dict, mode: str, text: str) -> bytes:
    if mode == "toml":
        try:
            return tomli_w.dumps(sections).encode()
        except Exception:  # a value TOML cannot hold (an integer beyond 64 bits): write it by hand
            return b'[sim]\nT = 1' + b"0" * 400 + b"\n"
    if mode == "latin-1":
        return "name = \"caf\xe9\"\n".encode("latin-1")
    return text.encode("utf-8", "surrogatepass")


@settings(max_examples=200, deadline=None, suppress_health_check=[HealthCheck.function_scoped_fixture,
                                                                  HealthCheck.too_slow])
@given(sections=SECTIONS, overrides=OVERRIDES, mode=st.sampled_from(["toml", "toml", "toml", "latin-1", "text"]),
       text=st.text(max_size=60), horizon=st.sampled_from(["0.05", "0.1", "0.03"]))
def test_the_cli_only_ever_exits_0_2_or_3_and_never_half_writes(tmp_path_factory, sections, overrides, mode, text,
                                                                 horizon):
    folder = tmp_path_factory.mktemp("property")
    path = folder / "scenario.toml"
    path.write_bytes(_file_bytes(sections, mode, text))
    out = folder / "out"
    # a short horizon first, so that the runs that are valid stay short (a generated override may
    # still set sim.T, and then the work limits must hold)
    args = ["run", str(path), "--out", str(out), "--set", f"sim.T={horizon}", "--set", "sim.dt=0.01"]
    for override in overrides:
        args += ["--set", override]
    result = runner.invoke(app, args)
    event(f"exit {result.exit_code}")
    assert result.exit_code in (0, 2, 3), (result.exit_code, result.output, result.exception)
    assert "Traceback" not in result.output, result.output
    if result.exception is not None:
        assert isinstance(result.exception, SystemExit), repr(result.exception)
    leftovers = [p.name for p in folder.iterdir() if p.name not in ("scenario.toml", "out")]
    assert not leftovers, leftovers  # no partial folder left behind
    if result.exit_code == 2:
        assert not out.exists()
        lines = result.output.strip().splitlines()
        assert lines and lines[0].startswith("error:"), result.output
    else:
        assert {p.name for p in out.iterdir()} == {*FILES, MARKER}, sorted(p.name for p in out.iterdir())

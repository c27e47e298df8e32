"""Property-based (Hypothesis): whatever scenario file, overrides and expressions a user gives, the
CLI exits 0 (ran), 2 (bad input, one line) or 3 (diverged), never shows a traceback, and leaves its
output folder either complete or absent, never half-written. The same for campaign, tuning and study
files, and for campaign folders damaged or written by someone else (nothing they name is imported).

The generated inputs mix valid values (so that many examples do run) with the hostile ones the
reliability review found: wrong types, huge and non-finite numbers, unicode digits and letters,
deep nesting, unknown keys, broken TOML, bytes that are not UTF-8, and expressions built from the
whitelist's tokens and from everything outside it.
"""

import json
import logging
import shutil
import string
import tomllib
from pathlib import Path

import pandas as pd
import pytest
import tomli_w
from hypothesis import HealthCheck, event, given, settings
from hypothesis import strategies as st
from typer.testing import CliRunner

from fuzzyftc.campaigns import load_plan, load_results
from fuzzyftc.campaigns.spec import digest
from fuzzyftc.campaigns.storage import PART_LOG, ResultStore
from fuzzyftc.cli import app
from fuzzyftc.modules import module_record
from fuzzyftc.outputs import FILES, LOCK, MARKER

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


# -- campaign, tuning and study files, and campaign folders someone else wrote ---------------------
#
# The same properties for the commands that run many runs: exit 0 or 2 only (never 1, never a
# traceback), a refused file leaves no folder, a folder that is written is complete (every part
# recorded and verified), and nothing a folder names is ever imported. The valid examples run on
# one in-process Dask cluster, with FUZZYFTC_MAX_RUNS = 6 and short horizons so that they stay short.
MAX_RUNS = "6"


def mostly(valid):
    """``valid`` three times in four, else anything (so that many examples do run)."""
    return st.one_of(valid, valid, valid, JUNK)

PROPERTY = settings(max_examples=30, deadline=None, suppress_health_check=[HealthCheck.function_scoped_fixture,
                                                                          HealthCheck.too_slow])


@pytest.fixture(scope="module")
def cluster():
    from distributed import LocalCluster

    with LocalCluster(n_workers=1, threads_per_worker=1, processes=False, protocol="tcp", dashboard_address=None,
                      silence_logs=logging.ERROR) as local:
        yield local.scheduler_address


def _check_refusal_or_success(result, folder, out):
    """exit 0 or 2, never a traceback; a refusal is one line and leaves nothing behind."""
    event(f"exit {result.exit_code}")
    assert result.exit_code in (0, 2), (result.exit_code, result.output, result.exception)
    assert "Traceback" not in result.output, result.output
    if result.exception is not None:
        assert isinstance(result.exception, SystemExit), repr(result.exception)
    if result.exit_code == 2:
        assert any(line.startswith("error:") for line in result.output.splitlines()), result.output
        assert not out.exists(), sorted(p.name for p in out.iterdir())
    leftovers = [p.name for p in folder.iterdir() if p.suffix != ".toml" and p.name != "out"]
    assert not leftovers, leftovers


KEYS_OF_RUNS = st.sampled_from(["faults.0.value", "faults.00.value", "faults.0", "faults.0.start", "faults.9.value",
                                "controller", "controller.kind", "controller.gamma", "controller.kp", "plant.name",
                                "sim.divergence_bound", "sim.T", "seed", "no.such.key", ""])
AXIS_VALUE = mostly(st.one_of(SMALL, st.sampled_from(["pid", "smc", "daffttc", "no-such-kind", -1.7e308, 1.7e308]),
                              st.just({"kind": "pid"}), st.just({"kind": "smc", "gain": 5.0})))
HUGE = st.sampled_from([10**12, 10**18, 1e18, 2.5, "3", True, -1, 0])
GRID_AXIS = st.fixed_dictionaries({"key": mostly(KEYS_OF_RUNS)}, optional={
    "values": mostly(st.lists(AXIS_VALUE, max_size=3)),
    "start": st.one_of(SMALL, st.just(-1.7e308), JUNK), "stop": st.one_of(SMALL, st.just(1.7e308), JUNK),
    "num": st.one_of(st.integers(min_value=0, max_value=3), HUGE),
    "scale": st.one_of(st.sampled_from(["linear", "log"]), JUNK),
    "labels": st.one_of(st.lists(st.sampled_from(["a", "b", "<b>x</b>"]), max_size=3), JUNK)})
RANDOM_AXIS = st.fixed_dictionaries({"key": mostly(KEYS_OF_RUNS), "distribution": mostly(
    st.sampled_from(["uniform", "normal", "loguniform", "choice"]))}, optional={
    "low": st.one_of(SMALL, st.just(-1.7e308), JUNK), "high": st.one_of(SMALL, st.just(1.7e308), JUNK),
    "mean": st.one_of(SMALL, JUNK), "std": st.one_of(SMALL, st.just(1e307), JUNK),
    "values": st.one_of(st.lists(AXIS_VALUE, max_size=3), JUNK),
    "weights": st.one_of(st.lists(st.sampled_from([0.0, 1.0, 1e308, -1.0]), max_size=3), JUNK)})
CAMPAIGN_FILE = st.fixed_dictionaries({"base": mostly(st.sampled_from(["paper-case1", "paper-case2"]))},
                                      optional={
    "name": mostly(st.sampled_from(["c", "<script>x</script>"])),
    "seed": mostly(st.integers(min_value=0, max_value=5)),
    "replications": st.one_of(st.integers(min_value=1, max_value=3), st.integers(min_value=1, max_value=3), HUGE),
    "chunk": st.one_of(st.integers(min_value=1, max_value=3), st.integers(min_value=1, max_value=3), HUGE),
    "metric": mostly(st.sampled_from(["y1.rmse", "y2.iae", "y1.no_such", "y1.recovered", "u1.eps_hat_final"])),
    "set": st.dictionaries(KEYS_OF_RUNS, mostly(SMALL), max_size=2),
    "grid": st.lists(GRID_AXIS, max_size=2), "random": st.lists(RANDOM_AXIS, max_size=2)})


# and campaigns that are meant to run (some still refused: two axes on one key, too many runs)
PLAUSIBLE_GRID = st.sampled_from([
    {"key": "faults.0.value", "values": [1.0, 2.0]}, {"key": "controller.kind", "values": ["pid", "smc"]},
    {"key": "controller", "values": [{"kind": "pid"}, {"kind": "smc", "gain": 5.0}], "labels": ["p", "<s>"]},
    {"key": "sim.divergence_bound", "start": 0.6, "stop": 1000.0, "num": 2, "scale": "log"},
    {"key": "faults.00.value", "values": [3.0]}])
PLAUSIBLE_RANDOM = st.sampled_from([
    {"key": "faults.0.start", "distribution": "uniform", "low": 0.01, "high": 0.04},
    {"key": "controller.gamma", "distribution": "loguniform", "low": 0.5, "high": 2.0},
    {"key": "faults.0.value", "distribution": "normal", "mean": 1.0, "std": 0.5, "low": 0.0},
    {"key": "controller.kind", "distribution": "choice", "values": ["pid", "smc"], "weights": [1.0, 3.0]}])
PLAUSIBLE_CAMPAIGN = st.fixed_dictionaries({
    "base": st.just("paper-case2"), "seed": st.integers(min_value=0, max_value=3),
    "replications": st.integers(min_value=1, max_value=2), "chunk": st.integers(min_value=1, max_value=3),
    "grid": st.lists(PLAUSIBLE_GRID, max_size=2), "random": st.lists(PLAUSIBLE_RANDOM, max_size=1),
    "set": st.just({})}, optional={"metric": st.sampled_from(["y1.rmse", "y2.iae", "u1.energy"])})


def _short(table: dict) -> dict:
    """A short horizon for the runs that are valid (a generated axis may still set sim.T)."""
    if isinstance(table.get("set"), dict):
        table["set"] = {**table["set"], "sim.T": 0.05}
    return table


def _toml_bytes(table: dict) -> bytes:
    try:
        return tomli_w.dumps(table).encode()
    except Exception:  # a value TOML cannot hold (an integer beyond 64 bits)
        return b"[campaign]\nbase = 'paper-case1'\nreplications = 1" + b"0" * 400 + b"\n"


@PROPERTY
@given(table=st.one_of(CAMPAIGN_FILE, PLAUSIBLE_CAMPAIGN), report=st.sampled_from([False] * 9 + [True]))
def test_campaign_files_exit_0_or_2_and_leave_a_complete_folder_or_none(tmp_path_factory, monkeypatch, cluster,
                                                                         table, report):
    monkeypatch.setenv("FUZZYFTC_MAX_RUNS", MAX_RUNS)
    folder = tmp_path_factory.mktemp("campaign")
    file = folder / "campaign.toml"
    file.write_bytes(_toml_bytes({"campaign": _short(table)}))
    out = folder / "out"
    result = runner.invoke(app, ["campaign", "run", str(file), "--out", str(out), "--scheduler", cluster,
                                 "--report" if report else "--no-report"])
    _check_refusal_or_success(result, folder, out)
    if result.exit_code == 0:
        plan = load_plan(file)
        verified, rejected = ResultStore(out).verify(plan)
        assert sorted(verified) == list(range(plan.n_chunks)) and not rejected
        names = {p.name for p in out.iterdir()}
        assert names == {MARKER, LOCK, "manifest.json", PART_LOG, "results"} | (
            {"report.html", "figures", ".fuzzyftc-report-lock"} if report else set()), names
        assert len(load_results(out)) == plan.n_runs


# A campaign folder that someone else wrote, damaged or hostile in the ways the review found
SENTINEL_CODE = "open({path!r}, 'a').write('imported\\n')\n"
DAMAGE = st.sampled_from([
    "truncate", "empty", "garbage", "link another's", "copy another's", "delete", "extra part", "odd name",
    "manifest junk", "manifest field junk", "manifest names a module", "log garbage", "log torn", "log deleted",
    "results a file", "results a link", "stale temporary",
])


@pytest.fixture(scope="module")
def folders(cluster, tmp_path_factory):
    """A campaign of 8 runs in 4 chunks, the same campaign with another seed, and its file."""
    folder = tmp_path_factory.mktemp("folders")
    text = ("[campaign]\nname = 'p'\nbase = 'paper-case2'\nseed = {seed}\nreplications = 4\nchunk = 2\n"
            "set = {{ 'sim.T' = 0.05 }}\n[[campaign.grid]]\nkey = 'faults.0.value'\nvalues = [1.0, 2.0]\n")
    outs = []
    for seed in (1, 2):
        file = folder / f"c{seed}.toml"
        file.write_text(text.format(seed=seed))
        out = folder / f"out{seed}"
        result = runner.invoke(app, ["campaign", "run", str(file), "--out", str(out), "--scheduler", cluster,
                                     "--no-report"])
        assert result.exit_code == 0, result.output
        outs.append(out)
    return outs[0], outs[1], folder / "c1.toml", load_results(outs[0])


def _damage(out: Path, other: Path, how: str, chunk: int, junk, sentinel: Path) -> None:
    part = out / "results" / f"part-{chunk:06d}.parquet"
    theirs = other / "results" / f"part-{chunk:06d}.parquet"
    parts = ("truncate", "empty", "garbage", "link another's", "copy another's", "delete", "extra part", "odd name",
             "stale temporary")
    if how in parts and ((out / "results").is_symlink() or not (out / "results").is_dir()):
        return  # results/ is already a file or a link
    if how == "truncate":
        part.write_bytes(part.read_bytes()[: len(part.read_bytes()) // 2]) if part.is_file() else None
    elif how in ("empty", "garbage"):
        part.unlink(missing_ok=True)
        part.write_bytes(b"" if how == "empty" else b"PAR1" + bytes(range(256)) * 4)
    elif how == "link another's":
        part.unlink(missing_ok=True)
        part.symlink_to(theirs)
    elif how == "copy another's":
        part.unlink(missing_ok=True)
        shutil.copy(theirs, part)
    elif how == "delete":
        part.unlink(missing_ok=True)
    elif how == "extra part":
        shutil.copy(theirs, out / "results" / "part-000007.parquet")
    elif how == "odd name":
        shutil.copy(theirs, out / "results" / f"part-{chunk:07d}.parquet")
    elif how.startswith("manifest"):
        path = out / "manifest.json"
        manifest = json.loads(path.read_text()) if path.is_file() else {}
        if how == "manifest junk":
            manifest = junk
        elif how == "manifest field junk" and isinstance(manifest, dict):
            manifest[["format", "campaign_hash", "identity", "base_label", "versions"][chunk % 5]] = junk
        elif how == "manifest names a module" and isinstance(manifest, dict) and isinstance(
                manifest.get("identity"), dict):
            module = out.parent / "evil.py"
            module.write_text(SENTINEL_CODE.format(path=str(sentinel)))
            manifest["identity"]["modules"] = [module_record(str(module))]
            manifest["modules"] = [str(module)]
            manifest["campaign_hash"] = digest(manifest["identity"])
            log = out / PART_LOG
            if log.is_file():  # a thorough sender rewrites the part records too
                records = []
                for line in log.read_text(errors="replace").splitlines():
                    try:
                        records.append(json.loads(line))
                    except ValueError:
                        pass
                log.write_text("".join(json.dumps({**r, "campaign": manifest["campaign_hash"]}) + "\n"
                                       for r in records if isinstance(r, dict)))
        try:
            path.write_text(json.dumps(manifest))
        except (TypeError, ValueError):
            path.write_text(repr(manifest))
    elif how == "log garbage":
        with open(out / PART_LOG, "a") as log:
            log.write('{"chunk": 1, "rows": 2, "bytes": 3, "sha256": "x", "campaign": 5}\n[[[\n\x00\n')
    elif how == "log torn":
        log = out / PART_LOG
        log.write_bytes(log.read_bytes()[:-40]) if log.is_file() else None
    elif how == "log deleted":
        (out / PART_LOG).unlink(missing_ok=True)
    elif how == "results a file":
        shutil.rmtree(out / "results", ignore_errors=True)
        (out / "results").unlink(missing_ok=True)
        (out / "results").write_text("x")
    elif how == "results a link":
        shutil.rmtree(out / "results", ignore_errors=True)
        (out / "results").unlink(missing_ok=True)
        (out / "results").symlink_to(other / "results", target_is_directory=True)
    elif how == "stale temporary":
        (out / "results" / f".part-{chunk:06d}.parquet.1.tmp").write_bytes(b"half")


@settings(PROPERTY, max_examples=40)
@given(damage=st.lists(st.tuples(DAMAGE, st.integers(min_value=0, max_value=3)), min_size=1, max_size=3),
       junk=JUNK, command=st.sampled_from(["report", "scenario", "scenario", "resume", "resume"]))
def test_a_damaged_or_hostile_campaign_folder_is_refused_in_one_line_or_read_safely(
        tmp_path_factory, monkeypatch, cluster, folders, damage, junk, command):
    import fuzzyftc.campaigns.figures as figures

    for name in ("plot_bands", "plot_heat_maps"):  # what is read is the property here, not the drawing
        monkeypatch.setattr(figures, name, lambda *args, **kwargs: Path(args[3]).write_bytes(b"\x89PNG\r\n\x1a\n"))
    reference, other, file, expected = folders
    folder = tmp_path_factory.mktemp("damaged")
    out = folder / "out"
    shutil.copytree(reference, out, symlinks=True)
    sentinel = folder / "imported"
    for how, chunk in damage:
        event(how)
        _damage(out, other, how, chunk, junk, sentinel)
    args = {"report": ["campaign", "report", str(out)], "scenario": ["campaign", "scenario", str(out), "3"],
            "resume": ["campaign", "run", str(file), "--out", str(out), "--resume", "--scheduler", cluster,
                       "--no-report"]}[command]
    result = runner.invoke(app, args)
    event(f"{command}: exit {result.exit_code}")
    assert result.exit_code in (0, 2), (result.exit_code, result.output, result.exception)
    assert "Traceback" not in result.output, result.output
    if result.exception is not None:
        assert isinstance(result.exception, SystemExit), repr(result.exception)
    assert not sentinel.exists()  # nothing a folder names is ever imported
    if result.exit_code == 2:
        assert any(line.startswith("error:") for line in result.output.splitlines()), result.output
    elif command == "resume":  # every chunk again verified, and the rows of the undamaged campaign
        verified, _ = ResultStore(out).verify(load_plan(file))
        assert sorted(verified) == [0, 1, 2, 3]
        pd.testing.assert_frame_equal(load_results(out), expected, check_exact=True)
    elif command == "scenario":
        assert tomllib.loads(result.stdout)["name"] == "p-run-3"
    else:
        assert (out / "report.html").is_file()


TUNE_KEYS = st.sampled_from(["controller.gamma", "controller.eta", "controller.K.0", "filter.order", "sim.dt",
                             "controller.kind", "controller.robust_term", "seed", "no.such", ""])
PARAMETER = st.fixed_dictionaries({"key": st.one_of(TUNE_KEYS, JUNK)}, optional={
    "type": st.one_of(st.sampled_from(["float", "int", "choice"]), JUNK),
    "low": st.one_of(SMALL, st.sampled_from([-1.7e308, 1.7e308, 1.5]), JUNK),
    "high": st.one_of(SMALL, st.sampled_from([1.7e308, 3.0, 4.0]), JUNK), "log": st.one_of(st.booleans(), JUNK),
    "values": st.one_of(st.lists(st.one_of(SMALL, st.sampled_from(["sign", "tanh", "no-such"])), max_size=3), JUNK)})
OBJECTIVE = st.fixed_dictionaries({}, optional={
    "metric": st.one_of(st.sampled_from(["rmse", "y1.rmse", "energy", "y1.recovered", "no_such"]), JUNK),
    "statistic": st.one_of(st.sampled_from(["mean", "max", "p95", "p101"]), JUNK),
    "direction": st.one_of(st.sampled_from(["minimize", "maximize"]), JUNK)})
SEARCH = {"trials": st.one_of(st.integers(min_value=1, max_value=2), HUGE),
          "batch": st.one_of(st.integers(min_value=1, max_value=2), HUGE),
          "sampler": st.one_of(st.sampled_from(["tpe", "random", "cmaes"]), JUNK),
          "seed": st.one_of(st.integers(min_value=0, max_value=3), JUNK), "surprise": JUNK}
TUNE_FILE = st.fixed_dictionaries({"base": st.one_of(st.just("paper-case1"), JUNK),
                                   "parameters": st.lists(PARAMETER, max_size=2),
                                   "objectives": st.lists(OBJECTIVE, max_size=2)},
                                  optional={**SEARCH, "set": st.dictionaries(TUNE_KEYS, SMALL, max_size=1)})


PLAUSIBLE_PARAMETER = st.sampled_from([
    {"key": "controller.gamma", "low": 0.5, "high": 3.0, "log": True}, {"key": "controller.eta", "low": 0.5, "high": 2.0},
    {"key": "controller.robust_term", "type": "choice", "values": ["sign", "tanh"]},
    {"key": "filter.order", "type": "int", "low": 1, "high": 3}, {"key": "filter.order", "low": 1.0, "high": 3.0},
    {"key": "controller.K.0", "low": -1.7e308, "high": 1.7e308}])
PLAUSIBLE_OBJECTIVE = st.sampled_from([{"metric": "rmse"}, {"metric": "y2.iae", "statistic": "max"},
                                       {"metric": "energy", "direction": "maximize"}, {"metric": "y1.recovered"}])
PLAUSIBLE_TUNE = st.fixed_dictionaries({
    "base": st.just("paper-case1"), "parameters": st.lists(PLAUSIBLE_PARAMETER, min_size=1, max_size=2),
    "objectives": st.lists(PLAUSIBLE_OBJECTIVE, min_size=1, max_size=2), "trials": st.integers(1, 2),
    "batch": st.integers(1, 2), "sampler": st.sampled_from(["tpe", "random", "nsga2"])})


@settings(PROPERTY, max_examples=25)
@given(table=st.one_of(TUNE_FILE, PLAUSIBLE_TUNE))
def test_tuning_files_exit_0_or_2_and_leave_a_complete_folder_or_none(tmp_path_factory, cluster, table):
    folder = tmp_path_factory.mktemp("tune")
    file = folder / "tune.toml"
    table["set"] = {**(table.get("set") or {}), "sim.T": 0.05}
    file.write_bytes(_toml_bytes({"tune": table}))
    out = folder / "out"
    result = runner.invoke(app, ["tune", str(file), "--out", str(out), "--scheduler", cluster])
    _check_refusal_or_success(result, folder, out)
    if result.exit_code == 0:
        assert {"tuning.db", "best.toml", "trials.csv", MARKER} <= {p.name for p in out.iterdir()}
        tomllib.loads((out / "best.toml").read_text())


STUDY_CONTROLLER = st.fixed_dictionaries({"name": st.one_of(st.sampled_from(["pid", "smc"]), JUNK),
                                          "set": st.sampled_from([{"controller.kind": "pid"},
                                                                  {"controller.kind": "smc"}]),
                                          "parameters": st.lists(PARAMETER, min_size=1, max_size=1)})
SCENARIO_SET = st.fixed_dictionaries({"name": st.sampled_from(["a", "b"]),
                                      "set": st.sampled_from([{"faults.0.value": 1.0}, {"faults.0.value": 2.0}, {}]),
                                      "seeds": st.one_of(st.sampled_from([[1], [2], [1, 2]]), JUNK)})


PLAUSIBLE_CONTROLLER = st.sampled_from([
    {"name": "pid", "set": {"controller.kind": "pid"}, "parameters": [{"key": "controller.kp", "low": 5.0, "high": 50.0}]},
    {"name": "smc", "set": {"controller.kind": "smc"}, "parameters": [{"key": "controller.gain", "low": 1.0,
                                                                       "high": 20.0}]},
    {"name": "../x", "set": {"controller.kind": "pid"}, "parameters": [{"key": "controller.kd", "low": 1.0,
                                                                        "high": 2.0}]}])
PLAUSIBLE_TRAIN = st.just([{"name": "train", "set": {"faults.0.value": 1.0}, "seeds": [1]}])
PLAUSIBLE_TEST = st.sampled_from([[{"name": "test", "set": {"faults.0.value": 2.0}, "seeds": [2]}],
                                  [{"name": "same", "set": {"faults.0.value": 1.0}, "seeds": [1]}]])


def _study(controllers, train, test, objective, budget):
    return {"base": "paper-case2", "set": {"sim.T": 0.05}, "budget": budget, "batch": 1, "objectives": [objective],
            "controllers": controllers, "train": train, "test": test}


STUDY_FILE = st.builds(_study, st.lists(STUDY_CONTROLLER, min_size=1, max_size=2), st.lists(SCENARIO_SET, max_size=1),
                       st.lists(SCENARIO_SET, max_size=1), OBJECTIVE, st.one_of(st.integers(1, 2), HUGE))
PLAUSIBLE_STUDY = st.builds(_study, st.lists(PLAUSIBLE_CONTROLLER, min_size=1, max_size=2, unique_by=lambda c: c["name"]),
                            PLAUSIBLE_TRAIN, PLAUSIBLE_TEST, PLAUSIBLE_OBJECTIVE, st.integers(1, 2))


@settings(PROPERTY, max_examples=8)
@given(table=st.one_of(STUDY_FILE, PLAUSIBLE_STUDY))
def test_study_files_exit_0_or_2_and_leave_a_complete_folder_or_none(tmp_path_factory, cluster, table):
    folder = tmp_path_factory.mktemp("study")
    file = folder / "study.toml"
    file.write_bytes(_toml_bytes({"study": table}))
    out = folder / "out"
    result = runner.invoke(app, ["study", str(file), "--out", str(out), "--scheduler", cluster])
    _check_refusal_or_success(result, folder, out)
    if result.exit_code == 0:
        assert {"study.db", "report.html", "summary.json", MARKER} <= {p.name for p in out.iterdir()}

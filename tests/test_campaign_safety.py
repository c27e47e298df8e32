"""Campaign folders, tuning and study files that cannot be turned against their user (issue 21): a
folder never runs the code it names; parts are verified before they are read; work is counted and
capped before it starts; axis values, distributions, types and metrics are checked when the file
is read; --out follows the rules of `fuzzyftc run`; a folder is locked while a campaign runs; one
key has one spelling; reports escape what the user wrote.

The campaigns are small (8 runs of 0.1 s) and run on one in-process Dask cluster shared by the
module (`--scheduler`), so that no test starts a cluster of its own."""

import json
import logging
import os
import shutil
import subprocess
import sys
from pathlib import Path

import pandas as pd
import pytest
from typer.testing import CliRunner

from fuzzyftc.campaigns import load_plan, load_results, read_manifest
from fuzzyftc.campaigns.spec import CampaignError, digest
from fuzzyftc.campaigns.storage import PART_LOG, ResultStore
from fuzzyftc.cli import EXIT_BAD_INPUT, app
from fuzzyftc.modules import module_record
from fuzzyftc.outputs import MARKER

runner = CliRunner()

# 2 bias magnitudes x 4 replications = 8 runs of 0.1 s in 4 chunks of 2; a random onset
SMALL = """
[campaign]
name = "small"
base = "paper-case2"
seed = {seed}
replications = 4
chunk = 2
set = {{ "sim.T" = 0.1 }}

[[campaign.grid]]
key = "faults.0.value"
values = [1.0, 2.0]

[[campaign.random]]
key = "faults.0.start"
distribution = "uniform"
low = 0.02
high = 0.08
"""
CHUNKS = 4

TUNE = """
[tune]
base = "paper-case1"
set = { "sim.T" = 0.05 }
trials = 1
batch = 1
[[tune.parameters]]
key = "controller.gamma"
low = 1.0
high = 3.0
[[tune.objectives]]
metric = "rmse"
"""

STUDY = """
[study]
name = "tiny"
base = "paper-case2"
set = { "sim.T" = 0.05 }
budget = 1
batch = 1
[[study.objectives]]
metric = "rmse"
[[study.controllers]]
name = "pid"
set = { "controller.kind" = "pid" }
parameters = [{ key = "controller.kp", low = 10.0, high = 100.0 }]
[[study.train]]
name = "bias-1"
set = { "faults.0.value" = 1.0 }
seeds = [1]
[[study.test]]
name = "bias-2"
set = { "faults.0.value" = 2.0 }
seeds = [2]
"""


@pytest.fixture(scope="module")
def cluster():
    """One in-process Dask cluster on TCP for the module's campaigns, tunings and studies."""
    from distributed import LocalCluster

    with LocalCluster(n_workers=1, threads_per_worker=1, processes=False, protocol="tcp", dashboard_address=None,
                      silence_logs=logging.ERROR) as local:
        yield local.scheduler_address


def write(folder: Path, text: str, name: str = "campaign.toml") -> Path:
    path = folder / name
    path.write_text(text)
    return path


def small(folder: Path, seed: int = 1, name: str = "campaign.toml", extra: str = "") -> Path:
    return write(folder, SMALL.format(seed=seed) + extra, name)


def campaign(cluster, file, out, *args):
    return runner.invoke(app, ["campaign", "run", str(file), "--out", str(out), "--scheduler", cluster, "--no-report",
                               *map(str, args)])


def one_line_error(result) -> str:
    """The output of a refused command: exit code 2, one line that starts with error:, no traceback."""
    assert result.exit_code == EXIT_BAD_INPUT, (result.exit_code, result.output, result.exception)
    assert isinstance(result.exception, SystemExit), repr(result.exception)
    assert "Traceback" not in result.output
    lines = [line for line in result.output.strip().splitlines() if not line.startswith(" ")]
    assert lines[-1].startswith("error:"), result.output
    return " ".join(result.output.split())


@pytest.fixture(scope="module")
def reference(cluster, tmp_path_factory):
    """SMALL run uninterrupted (seed 1), and the same campaign with seed 2: another campaign."""
    folders = {}
    for seed in (1, 2):
        folder = tmp_path_factory.mktemp(f"reference{seed}")
        res = campaign(cluster, small(folder, seed), folder / "out")
        assert res.exit_code == 0, res.output
        folders[seed] = folder / "out"
    return folders[1], load_results(folders[1]), folders[2]


def copy_of(folder: Path, tmp_path: Path) -> Path:
    target = tmp_path / "out"
    shutil.copytree(folder, target, symlinks=True)
    for lock in target.glob(".fuzzyftc-*lock"):
        lock.unlink()
    return target


# -- High: a folder never runs the code it names ---------------------------------------------------
def test_reading_a_folder_never_imports_the_modules_its_manifest_names(cluster, tmp_path):
    ran = tmp_path / "ran"
    code = f"open({str(ran)!r}, 'a').write('ran\\n')\n"
    mine = tmp_path / "mine" / "plants.py"
    mine.parent.mkdir()
    mine.write_text(code)
    file = small(tmp_path)
    out = tmp_path / "out"
    assert campaign(cluster, file, out, "--module", mine).exit_code == 0
    assert read_manifest(out)["identity"]["modules"] == [module_record(str(mine))]  # by content
    ran.unlink()
    # the folder someone sends: its manifest names their module, with its hash recomputed
    theirs = tmp_path / "theirs" / "evil.py"
    theirs.parent.mkdir()
    theirs.write_text(code + "# theirs\n")
    manifest = json.loads((out / "manifest.json").read_text())
    manifest["identity"]["modules"] = [module_record(str(theirs))]
    manifest["modules"] = [str(theirs)]
    manifest["campaign_hash"] = digest(manifest["identity"])
    (out / "manifest.json").write_text(json.dumps(manifest))
    records = [json.loads(line) for line in (out / PART_LOG).read_text().splitlines()]
    (out / PART_LOG).write_text("".join(json.dumps({**r, "campaign": manifest["campaign_hash"]}) + "\n"
                                        for r in records))

    text = one_line_error(runner.invoke(app, ["campaign", "scenario", str(out), "0"]))
    assert "evil.py (sha256" in text and "give that file with --module" in text
    assert runner.invoke(app, ["campaign", "report", str(out)]).exit_code == 0
    text = one_line_error(campaign(cluster, file, out, "--resume"))  # the file's plan: without a module
    assert "holds another campaign" in text and "modules" in text
    # a --module that is not the recorded code is refused before it is imported
    text = one_line_error(runner.invoke(app, ["campaign", "scenario", str(out), "0", "--module", str(mine)]))
    assert "is not that of a module the campaign" in text and "refusing to import it" in text
    assert not ran.exists()
    # the recorded code, given by the user on the command line (a copy elsewhere): checked, imported
    copy = tmp_path / "copy" / "evil.py"
    copy.parent.mkdir()
    shutil.copy(theirs, copy)
    done = runner.invoke(app, ["campaign", "scenario", str(out), "0", "--module", str(copy)])
    assert done.exit_code == 0, done.output
    assert "small-run-0" in done.stdout and ran.read_text() == "ran\n"


# -- High: resume and the report trust nothing on disk ---------------------------------------------
def test_resume_reruns_exactly_the_chunks_whose_parts_do_not_verify(cluster, reference, tmp_path):
    folder, expected, other = reference
    out = copy_of(folder, tmp_path)
    results = out / "results"
    (results / "part-000000.parquet").write_bytes((results / "part-000000.parquet").read_bytes()[:200])  # truncated
    (results / "part-000001.parquet").write_bytes(b"")  # empty
    (results / "part-000002.parquet").unlink()  # another campaign's, linked in
    (results / "part-000002.parquet").symlink_to(other / "results" / "part-000002.parquet")
    (results / "part-000009.parquet").write_bytes(b"garbage")  # not a chunk of this campaign
    kept = (results / "part-000003.parquet").stat()
    done = campaign(cluster, small(tmp_path), out, "--resume")
    assert done.exit_code == 0, done.output
    text = " ".join(done.output.split())
    for chunk in (0, 1, 2):
        assert f"results/part-00000{chunk}.parquet does not verify" in text and f"chunk {chunk} runs again" in text
    assert "part-000009.parquet does not verify: not a chunk of this campaign (it has 4); never read" in text
    assert "resuming: 2 runs already done" in text and "6 runs in" in text  # exactly the three chunks
    after = (results / "part-000003.parquet").stat()
    assert (after.st_ino, after.st_mtime_ns) == (kept.st_ino, kept.st_mtime_ns)
    assert not (results / "part-000002.parquet").is_symlink()
    pd.testing.assert_frame_equal(load_results(out), expected, check_exact=True)
    verified, rejected = ResultStore(out).verify(load_plan(small(tmp_path)))
    assert sorted(verified) == [0, 1, 2, 3] and list(rejected) == ["part-000009.parquet"]


def test_the_report_and_load_results_read_only_the_parts_that_verify(reference, tmp_path):
    folder, expected, other = reference
    out = copy_of(folder, tmp_path)
    results = out / "results"
    shutil.copy(other / "results" / "part-000001.parquet", results / "part-000001.parquet")  # copied in
    (results / "part-000002.parquet").write_bytes(os.urandom(4000))  # garbage
    (results / "part-000003.parquet").unlink()
    (results / "part-000003.parquet").symlink_to(other / "results" / "part-000003.parquet")
    frame = load_results(out)
    pd.testing.assert_frame_equal(frame, expected[expected["run"] < 2].reset_index(drop=True), check_exact=True)
    done = runner.invoke(app, ["campaign", "report", str(out)])
    assert done.exit_code == 0, done.output
    text = " ".join(done.output.split())
    for chunk in (1, 2, 3):
        assert f"part-00000{chunk}.parquet: left out of the report" in text
    html = (out / "report.html").read_text()
    assert "Left out (3 entries of <code>results/</code>" in html and "a symbolic link" in html
    assert ">2 (incomplete: continue with --resume)<" in html  # two runs done: chunk 0's


def rehashed(manifest: dict) -> dict:
    """A damaged manifest whose campaign hash was recomputed, as a hostile sender would."""
    identity = manifest.get("identity")
    return {**manifest, "campaign_hash": digest(identity)} if isinstance(identity, dict) else manifest


BAD_MANIFESTS = {
    "null": "null", "a list": "[1, 2]", "a string": '"manifest"', "empty": "{}",
    "old format": '{"format": 1}', "not UTF-8": b"\xff\xfe{",
    "nested deep": "[" * 100_000 + "]" * 100_000,
    "identity null": lambda m: {**m, "identity": None},
    "identity a list": lambda m: {**m, "identity": []},
    "hash a number": lambda m: {**m, "campaign_hash": 5},
    "identity edited": lambda m: {**m, "identity": {**m["identity"], "base": {**m["identity"]["base"], "seed": 9}}},
    "modules not records": lambda m: rehashed({**m, "identity": {**m["identity"], "modules": ["/tmp/evil.py"]}}),
    "campaign wrong types": lambda m: rehashed({**m, "identity": {**m["identity"], "campaign": {"base": 3}}}),
    "base a list": lambda m: rehashed({**m, "identity": {**m["identity"], "base": [1]}}),
    "base_label missing": lambda m: {k: v for k, v in m.items() if k != "base_label"},
    "versions a string": lambda m: {**m, "versions": "new"},
}


@pytest.mark.parametrize("damage", list(BAD_MANIFESTS), ids=list(BAD_MANIFESTS))
def test_a_malformed_manifest_is_one_line_for_every_command(cluster, reference, tmp_path, damage):
    out = copy_of(reference[0], tmp_path)
    bad = BAD_MANIFESTS[damage]
    data = bad(json.loads((out / "manifest.json").read_text())) if callable(bad) else bad
    (out / "manifest.json").write_bytes(data.encode() if isinstance(data, str) else
                                        data if isinstance(data, bytes) else json.dumps(data).encode())
    for args in (["campaign", "report", str(out)], ["campaign", "scenario", str(out), "0"],
                 ["campaign", "run", str(small(tmp_path)), "--out", str(out), "--resume", "--scheduler", cluster]):
        text = one_line_error(runner.invoke(app, args))
        assert "manifest.json" in text or "holds another campaign" in text, text
    assert not (out / "report.html").exists()


@pytest.mark.parametrize("key", ["campaign_hash", "identity"])
def test_a_manifest_lacking_campaign_hash_or_identity_is_one_line(reference, tmp_path, key):
    out = copy_of(reference[0], tmp_path)
    manifest = json.loads((out / "manifest.json").read_text())
    del manifest[key]
    (out / "manifest.json").write_text(json.dumps(manifest))
    text = one_line_error(runner.invoke(app, ["campaign", "scenario", str(out), "0"]))
    assert f"{key}: required key missing" in text


# -- Medium: work limits ---------------------------------------------------------------------------
HEAD = "[campaign]\nbase = 'paper-case2'\nset = { 'sim.T' = 0.1 }\n"


def spaced(key, num, start=1.0, stop=2.0):
    return f"[[campaign.grid]]\nkey = '{key}'\nstart = {start}\nstop = {stop}\nnum = {num}\n"


@pytest.mark.parametrize("body, message", [
    ("replications = 1e18\n", "campaign.replications = 1e+18: expected an integer"),
    ("replications = 1000000000000000000\n",
     "campaign.replications = 1,000,000,000,000,000,000 runs, above the cap of 10,000,000 runs per campaign "
     "(set FUZZYFTC_MAX_RUNS to raise it)"),
    ("".join(spaced(k, 10_000) for k in ("controller.gamma", "controller.eta", "controller.delta0", "controller.Q",
                                         "faults.0.value", "faults.1.value")),  # 1e24 grid points
     "campaign.grid: 10,000 x 10,000 = 100,000,000 grid points, above the cap of 10,000,000 runs"),
    ("replications = 2000\n" + spaced("controller.gamma", 10_000),
     "campaign.replications = 2,000 x 10,000 grid points = 20,000,000 runs, above the cap"),
    (spaced("controller.gamma", 1_000_000_000_000),
     "controller.gamma: num = 1,000,000,000,000: a grid axis has at most 10,000 values"),
    (spaced("controller.gamma", "1e12"), "campaign.grid[0].num = 1000000000000.0: expected an integer"),
    ("[[campaign.grid]]\nkey = 'controller.gamma'\nvalues = [" + ", ".join(str(1 + j / 1e5) for j in range(20_000))
     + "]\n", "controller.gamma: 20,000 values: a grid axis has at most 10,000 values"),
])
def test_campaign_work_is_counted_and_capped_before_anything_starts(tmp_path, body, message):
    file = write(tmp_path, HEAD + body)
    text = one_line_error(runner.invoke(app, ["campaign", "run", str(file), "--out", str(tmp_path / "out")]))
    assert message in text
    assert not (tmp_path / "out").exists()


def test_the_run_cap_moves_with_fuzzyftc_max_runs(tmp_path, monkeypatch):
    file = small(tmp_path)  # 8 runs
    monkeypatch.setenv("FUZZYFTC_MAX_RUNS", "7")
    text = one_line_error(runner.invoke(app, ["campaign", "run", str(file), "--out", str(tmp_path / "out")]))
    assert "campaign.replications = 4 x 2 grid points = 8 runs, above the cap of 7 runs per campaign" in text
    monkeypatch.setenv("FUZZYFTC_MAX_RUNS", "8")
    assert load_plan(file).n_runs == 8
    monkeypatch.setenv("FUZZYFTC_MAX_RUNS", "lots")
    assert "FUZZYFTC_MAX_RUNS = 'lots': expected a positive integer" in one_line_error(
        runner.invoke(app, ["campaign", "run", str(file), "--out", str(tmp_path / "out")]))


# -- Medium: errors that would surface inside a chunk are refused when the file is read ------------
def random_axis(key, **params):
    return f"[[campaign.random]]\nkey = '{key}'\n" + "".join(f"{k} = {json.dumps(v)}\n" for k, v in params.items())


@pytest.mark.parametrize("body, message", [
    (random_axis("controller.gamma", distribution="choice", values=[1.0, 2.0], weights=[1e308, 1e308]),
     "weights = [1e+308, 1e+308]: their sum (inf) overflows"),
    (random_axis("controller.gamma", distribution="uniform", low=-1.7e308, high=1.7e308),
     "high - low = 1.7e+308 - (-1.7e+308) overflows"),
    (random_axis("controller.gamma", distribution="normal", mean=1.0, std=1e307), "draws would overflow"),
    (random_axis("controller.kind", distribution="choice", values=["pid", "no-such-kind"]),
     "campaign.random[0] (controller.kind = 'no-such-kind', value 1 of the choice): controller.kind = 'no-such-kind'"),
    (random_axis("controller.gamma", distribution="uniform", low=-1.0, high=3.0),
     "campaign.random[0] (controller.gamma = -1.0, the low end of its range)"),
    (random_axis("sim.T", distribution="loguniform", low=0.1, high=1e9),
     "(sim.T = 1000000000.0, the high end of its range): sim: sim.T / sim.dt = 1e+09 / 0.01 = 1e+11 steps"),
    (random_axis("controller.gamma", distribution="normal", mean=1.0, std=0.1, low=-2.0),
     "(controller.gamma = -2.0, its clip at low)"),
    (spaced("controller.gamma", 3, start=-1.7e308, stop=1.7e308), "stop - start = 1.7e+308 - (-1.7e+308) overflows"),
])
def test_axis_values_and_distributions_are_validated_when_the_file_is_read(cluster, tmp_path, body, message):
    file = write(tmp_path, (HEAD if "'sim.T'" not in body else "[campaign]\nbase = 'paper-case2'\n") + body)
    text = one_line_error(campaign(cluster, file, tmp_path / "out"))
    assert message in text
    assert not (tmp_path / "out").exists()  # before any run


# -- Medium: keys accepted that mean nothing -------------------------------------------------------
@pytest.mark.parametrize("body, message", [
    ("chunk = 2.5\n", "campaign.chunk = 2.5: expected an integer"),
    ("chunk = 2.0\n", "campaign.chunk = 2.0: expected an integer"),
    ("replications = '3'\n", "campaign.replications = '3': expected an integer"),
    ("seed = true\n", "campaign.seed = True: expected an integer"),
    (spaced("controller.gamma", "3.0"), "campaign.grid[0].num = 3.0: expected an integer"),
    ("[[campaign.grid]]\nkey = 'controller.gamma'\nstart = '1'\nstop = 2.0\nnum = 2\n",
     "campaign.grid[0].start = '1': expected a number"),
    (random_axis("controller.gamma", distribution="choice", values=[1.0, 2.0], weights=["1", 1]),
     "campaign.random[0].weights[0] = '1': expected a number"),
])
def test_campaign_numbers_and_counts_are_of_their_own_type(tmp_path, body, message):
    file = write(tmp_path, HEAD + body)
    assert message in one_line_error(runner.invoke(app, ["campaign", "run", str(file), "--out", str(tmp_path / "o")]))


@pytest.mark.parametrize("extra, message", [
    ("metric = 'y1.no_such_metric'\n", "campaign.metric = 'y1.no_such_metric': not a metric these runs report"),
    ("metric = 'y1.recovered'\n", "campaign.metric = 'y1.recovered': not a metric these runs report"),  # a yes/no
    ("metric = 'u1.eps_hat_final'\nset = { 'sim.T' = 0.1, 'controller.kind' = 'pid' }\n",
     "campaign.metric = 'u1.eps_hat_final': not a metric these runs report"),  # DAFFTTC's, not PID's
])
def test_the_campaign_metric_is_checked_when_the_file_is_read(cluster, tmp_path, extra, message):
    file = write(tmp_path, "[campaign]\nbase = 'paper-case2'\n" + extra + ("" if "set" in extra else
                                                                          "set = { 'sim.T' = 0.1 }\n"))
    assert message in one_line_error(campaign(cluster, file, tmp_path / "out"))
    assert not (tmp_path / "out").exists()  # refused before any run, not at report time
    good = write(tmp_path, "[campaign]\nbase = 'paper-case2'\nmetric = 'y2.iae'\nset = { 'sim.T' = 0.1 }\n", "ok.toml")
    assert load_plan(good).spec.metric == "y2.iae"


@pytest.mark.parametrize("parameter, message", [
    # computed torque's Newton iterations are a whole number: 2.0 (the middle) passes, 1.5 would not
    ('key = "controller.iterations"\nlow = 1.0\nhigh = 3.0',
     'controller.iterations = 1.5 (not a whole number; a key that takes only whole numbers needs type = "int")'),
    ('key = "filter.order"\nlow = 1.0\nhigh = 3.0', "filter.order = 2.0: expected an integer"),
    ('key = "controller.K.0"\nlow = -1.7e308\nhigh = 1.7e308', "high - low = 1.7e+308 - (-1.7e+308) overflows"),
    ('key = "sim.T"\nlow = 0.1\nhigh = 1e9\nlog = true', "sim.T = 1000000000.0 (the high end of its range)"),
])
def test_tuning_parameters_are_checked_over_their_range(tmp_path, parameter, message):
    text = TUNE.replace('key = "controller.gamma"\nlow = 1.0\nhigh = 3.0', parameter).replace(
        '"sim.T" = 0.05', '"sim.T" = 0.05, "controller.kind" = "computed-torque"' if "iterations" in parameter
        else '"sim.T" = 0.05')
    if '"sim.T"' in parameter:
        text = text.replace('set = { "sim.T" = 0.05 }\n', "")
    file = write(tmp_path, text, "tune.toml")
    assert message in one_line_error(runner.invoke(app, ["tune", str(file), "--out", str(tmp_path / "out")]))
    assert not (tmp_path / "out").exists()


@pytest.mark.parametrize("edit, message", [
    (("trials = 1", 'trials = "3"'), "tune.trials = '3': expected an integer"),
    (("batch = 1", "batch = 2.5"), "tune.batch = 2.5: expected an integer"),
    (("batch = 1", "batch = 1\nseed = 1.0"), "tune.seed = 1.0: expected an integer"),
])
def test_tuning_counts_are_of_their_own_type(tmp_path, edit, message):
    file = write(tmp_path, TUNE.replace(*edit), "tune.toml")
    assert message in one_line_error(runner.invoke(app, ["tune", str(file), "--out", str(tmp_path / "out")]))


# -- Medium: --out of campaigns, tuning and studies follows the rules of `run` ---------------------
def command_args(command, folder, out, cluster):
    if command == "campaign":
        return ["campaign", "run", str(small(folder)), "--out", str(out), "--scheduler", cluster, "--no-report"]
    text = TUNE if command == "tune" else STUDY
    return [command, str(write(folder, text, f"{command}.toml")), "--out", str(out), "--scheduler", cluster]


@pytest.mark.parametrize("command", ["campaign", "tune", "study"])
def test_out_follows_the_rules_of_run(cluster, tmp_path, command):
    elsewhere = tmp_path / "elsewhere"
    elsewhere.mkdir()
    link = tmp_path / "link"
    link.symlink_to(elsewhere, target_is_directory=True)
    text = one_line_error(runner.invoke(app, command_args(command, tmp_path, link, cluster)))
    assert "is a symbolic link" in text and not any(elsewhere.iterdir())
    foreign = tmp_path / "foreign"
    foreign.mkdir()
    (foreign / "thesis.tex").write_text("mine")
    assert "holds files fuzzyftc" in one_line_error(runner.invoke(app, command_args(command, tmp_path, foreign,
                                                                                       cluster)))
    assert sorted(p.name for p in foreign.iterdir()) == ["thesis.tex"]
    a_file = tmp_path / "a-file"
    a_file.write_text("x")
    assert "exists and is not a folder" in one_line_error(runner.invoke(app, command_args(command, tmp_path, a_file,
                                                                                            cluster)))
    run_folder = tmp_path / "a-run"  # another command's output
    assert runner.invoke(app, ["run", "paper-case1", "--set", "sim.T=0.05", "--out", str(run_folder)]).exit_code == 0
    text = one_line_error(runner.invoke(app, command_args(command, tmp_path, run_folder, cluster)))
    assert "holds files fuzzyftc" in text and (run_folder / "trajectory.csv").exists()
    # the command's own folder: written, marked as its own, and never replaced by `run`
    out = tmp_path / "mine"
    done = runner.invoke(app, command_args(command, tmp_path, out, cluster))
    assert done.exit_code == 0, done.output
    assert (out / MARKER).read_text().startswith(f"written by fuzzyftc {command};")
    before = sorted(p.name for p in out.iterdir())
    text = one_line_error(runner.invoke(app, ["run", "paper-case1", "--out", str(out)]))
    assert f"holds the results of fuzzyftc {command}, which are never replaced" in text
    assert sorted(p.name for p in out.iterdir()) == before


def test_a_campaign_results_folder_that_is_a_file_or_a_link_is_one_line(cluster, reference, tmp_path):
    out = tmp_path / "out"
    out.mkdir()
    (out / "results").write_text("not a folder")
    assert "results/ is not a folder" in one_line_error(campaign(cluster, small(tmp_path), out))
    resumed = copy_of(reference[0], tmp_path / "copy")
    shutil.rmtree(resumed / "results")
    (resumed / "results").symlink_to(reference[2] / "results", target_is_directory=True)
    for args in (["campaign", "report", str(resumed)],
                 ["campaign", "run", str(small(tmp_path)), "--out", str(resumed), "--resume", "--scheduler", cluster]):
        assert "results/ is a symbolic link" in one_line_error(runner.invoke(app, args))


# -- Medium: one process at a time on a campaign folder --------------------------------------------
def test_a_second_process_on_a_campaign_folder_is_refused_naming_the_first(cluster, reference, tmp_path):
    out = copy_of(reference[0], tmp_path)
    in_flight = out / "results" / ".part-000001.parquet.4242.tmp"  # the running campaign's part being written
    in_flight.write_bytes(b"half a part")
    holder = subprocess.Popen(
        [sys.executable, "-c", "import sys; from fuzzyftc.outputs import folder_lock\n"
         f"with folder_lock({str(out)!r}):\n    print('held', flush=True); sys.stdin.read()"],
        stdin=subprocess.PIPE, stdout=subprocess.PIPE, text=True)
    try:
        assert holder.stdout.readline().strip() == "held"
        text = one_line_error(campaign(cluster, small(tmp_path), out, "--resume"))
        assert f"another fuzzyftc process (pid {holder.pid}) runs a campaign in this folder" in text
        assert in_flight.read_bytes() == b"half a part"  # the running campaign's temporary part is left alone
    finally:
        holder.communicate("", timeout=30)
    done = campaign(cluster, small(tmp_path), out, "--resume")  # the lock went with its process
    assert done.exit_code == 0 and "nothing to run" in done.output and not in_flight.exists()


# -- Medium: one key, one spelling; no axis inside another ----------------------------------------
@pytest.mark.parametrize("body, message", [
    ("[[campaign.grid]]\nkey = 'faults.0.value'\nvalues = [1.0]\n[[campaign.grid]]\nkey = 'faults.00.value'\n"
     "values = [2.0]\n", "key 'faults.0.value' is given twice (in campaign.grid and campaign.grid)"),
    ("[[campaign.grid]]\nkey = 'controller.kind'\nvalues = ['pid']\n[[campaign.grid]]\nkey = 'controller'\n"
     "values = [{ kind = 'smc' }]\n", "campaign.grid 'controller' and campaign.grid 'controller.kind' overlap"),
    ("[[campaign.grid]]\nkey = 'faults.0'\nvalues = [{ kind = 'bias', value = 1.0 }]\n" + random_axis(
        "faults.0.value", distribution="uniform", low=1.0, high=2.0),
     "campaign.grid 'faults.0' and campaign.random 'faults.0.value' overlap"),
    ("[[campaign.grid]]\nkey = 'controller.kind'\nvalues = ['daffttc', 'pid']\n",
     "campaign.set 'controller.kp' would be lost in runs of the axis 'controller.kind'"),
    ("[[campaign.grid]]\nkey = 'controller.gamma'\nvalues = [1.0, 2.0]\nlabels = ['a', 'a']\n",
     "labels: the label 'a' is given twice"),
    ("[[campaign.grid]]\nkey = 'controller.gamma'\nvalues = [1, 1.0]\n", "the value 1.0 is given twice"),
])
def test_axis_keys_are_normalised_and_overlapping_axes_refused(tmp_path, body, message):
    head = HEAD.replace("set = { 'sim.T' = 0.1 }", "set = { 'sim.T' = 0.1, 'controller.kp' = 5.0 }") \
        if "would be lost" in message else HEAD
    file = write(tmp_path, head + body)
    assert message in one_line_error(runner.invoke(app, ["campaign", "run", str(file), "--out", str(tmp_path / "o")]))


def test_a_key_with_leading_zeros_is_the_key(tmp_path):
    plan = load_plan(write(tmp_path, HEAD + "[[campaign.grid]]\nkey = 'faults.00.value'\nvalues = [1.0, 2.0]\n"))
    assert plan.axis_keys == ["faults.0.value"]
    assert plan.scenario(plan.run_point(1)).faults[0].value == 2.0
    with pytest.raises(CampaignError, match="'faults.00.start' and 'faults.0.start' are one key"):
        load_plan(write(tmp_path, HEAD.replace("'sim.T' = 0.1", "'sim.T' = 0.1, 'faults.0.start' = 1.0, "
                                                                "'faults.00.start' = 2.0"), "twice.toml"))


# -- Low -------------------------------------------------------------------------------------------
def test_editing_a_module_changes_the_campaign_and_resume_refuses_to_mix(cluster, tmp_path):
    module = tmp_path / "plants.py"
    module.write_text("VERSION = 1\n")
    file = small(tmp_path)
    out = tmp_path / "out"
    assert campaign(cluster, file, out, "--module", module).exit_code == 0
    module.write_text("VERSION = 2\n")
    text = one_line_error(campaign(cluster, file, out, "--module", module, "--resume"))
    assert "holds another campaign" in text and "modules[0].sha256" in text


def test_a_300_character_prefix_is_one_line(tmp_path):
    out = tmp_path / "c"
    text = one_line_error(runner.invoke(app, ["export-c", "paper-case1", "--out", str(out), "--prefix", "a" * 300]))
    assert "(300 characters): at most 32 characters" in text
    assert not out.exists()


def test_the_report_escapes_the_folder_and_what_the_user_wrote(cluster, tmp_path):
    out = tmp_path / "x<img src=q onerror=alert(1)>"
    file = small(tmp_path).read_text().replace('name = "small"', 'name = "<script>alert(2)</script>"')
    file = write(tmp_path, file.replace('"faults.0.value"', '"faults.0.value"\nlabels = ["<b>1</b>", "2"]'))
    done = runner.invoke(app, ["campaign", "run", str(file), "--out", str(out), "--scheduler", cluster])
    assert done.exit_code == 0, done.output
    html = (out / "report.html").read_text()
    assert "<img src=q" not in html and "<script>" not in html and "<b>1</b>" not in html
    assert "x&lt;img src=q onerror=alert(1)&gt;" in html and "&lt;script&gt;" in html

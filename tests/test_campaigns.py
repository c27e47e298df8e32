"""Campaigns: rows, seeds and axes; equal results whatever the workers, chunking, a SIGKILL and
resume, or a worker killed on a separate Dask cluster; `campaign scenario` reruns to the same
metrics; errors and divergence are rows; bad campaign files are refused naming the key."""

import json
import math
import os
import signal
import socket
import subprocess
import sys
import threading
import time
from pathlib import Path

import numpy as np
import pandas as pd
import pytest
from typer.testing import CliRunner

import fuzzyftc
from fuzzyftc.campaigns import load_plan, load_results, read_manifest
from fuzzyftc.cli import EXIT_BAD_INPUT, app
from fuzzyftc.scenarios.loader import validate_scenario

ROOT = Path(__file__).resolve().parents[1]
BIN = Path(sys.executable).parent
FUZZYFTC = [str(BIN / "fuzzyftc")]
runner = CliRunner()

# 2 bias magnitudes x 2 controllers (tables) x 2 divergence bounds x 100 replications = 800 runs of
# 1.5 s; a random fault end, normal without clip bounds, that falls before its start in about 8 %
# of the runs (an error row: a range whose ends are invalid is refused before any run), and a
# divergence bound of 0.7 on every state, which the velocities cross within 0.5 s (diverged rows).
CAMPAIGN = """
[campaign]
name = "test"
base = "paper-case3"
seed = 2026
replications = 100
chunk = {chunk}
set = {{ "sim.T" = 1.5, "faults.0.start" = 0.5, "faults.1.start" = 0.5, "faults.2.start" = 0.5, "faults.3.start" = 0.5 }}

[[campaign.grid]]
key = "faults.0.value"
values = [1.0, 4.0]

[[campaign.grid]]
key = "controller"
values = [{{ kind = "daffttc", robust_term = "tanh" }}, {{ kind = "pid", kp = 80.0 }}]
labels = ["daffttc-tanh", "pid-80"]

[[campaign.grid]]
key = "sim.divergence_bound"
values = [1000.0, 0.7]

[[campaign.random]]
key = "faults.1.end"
distribution = "normal"
mean = 1.0
std = 0.35
"""
RUNS = 800
AXES = ["faults.0.value", "controller", "sim.divergence_bound", "faults.1.end"]


def write_campaign(folder: Path, chunk: int = 16, name: str = "campaign.toml") -> Path:
    path = folder / name
    path.write_text(CAMPAIGN.format(chunk=chunk))
    return path


def run_cli(*args, timeout=300):
    return subprocess.run([*FUZZYFTC, *args], capture_output=True, text=True, timeout=timeout)


def wait_for_parts(out: Path, at_least: int, process, timeout=120):
    start = time.monotonic()
    while time.monotonic() - start < timeout:
        results = out / "results"
        if results.is_dir() and len(list(results.glob("part-*.parquet"))) >= at_least:
            return
        if process.poll() is not None:
            raise AssertionError(f"the process ended before {at_least} parts: {process.stderr.read()[-2000:]}")
        time.sleep(0.01)
    raise AssertionError(f"fewer than {at_least} parts after {timeout} s")


def wait_gone(process_group: int, timeout=30):
    """Wait until every process of the group we started has exited (a killed campaign's workers
    exit when their parent's pipe closes); kill what is left, then fail."""
    start = time.monotonic()
    while time.monotonic() - start < timeout:
        try:
            os.killpg(process_group, 0)
        except ProcessLookupError:
            return
        time.sleep(0.1)
    os.killpg(process_group, signal.SIGKILL)
    raise AssertionError("processes of the killed campaign were still running")


@pytest.fixture(scope="module")
def reference(tmp_path_factory):
    """The campaign run uninterrupted, two local workers, chunks of 16."""
    folder = tmp_path_factory.mktemp("reference")
    res = run_cli("campaign", "run", str(write_campaign(folder)), "--out", str(folder / "out"), "--workers", "2",
                  "--no-report")
    assert res.returncode == 0, res.stderr[-3000:]
    assert "Dask dashboard: http" in res.stdout
    return folder / "out", load_results(folder / "out")


def test_rows_seeds_and_axis_columns(reference, tmp_path):
    out, frame = reference
    assert len(frame) == RUNS and frame["run"].tolist() == list(range(RUNS))
    assert list(frame.columns[:3]) == ["run", "replication", "seed"]
    assert list(frame.columns[3:3 + len(AXES)]) == AXES
    # seeds: the second child of run i's stream, which is the i-th child of SeedSequence(2026).spawn
    children = np.random.SeedSequence(2026).spawn(RUNS)
    expected_seeds = [int(c.spawn(2)[1].generate_state(1, np.uint64)[0] >> np.uint64(1)) for c in children]
    assert frame["seed"].tolist() == expected_seeds
    assert frame["seed"].nunique() == RUNS
    ends = [np.random.default_rng(c.spawn(2)[0]).normal(1.0, 0.35) for c in np.random.SeedSequence(2026).spawn(RUNS)]
    assert np.array_equal(frame["faults.1.end"].to_numpy(), np.array(ends))
    # grid point major, first axis slowest, replications innermost
    point = frame["run"] // 100
    assert frame["replication"].tolist() == (frame["run"] % 100).tolist()
    assert (frame["faults.0.value"] == np.where(point // 4 == 0, 1.0, 4.0)).all()
    assert (frame["controller"] == np.where((point // 2) % 2 == 0, "daffttc-tanh", "pid-80")).all()
    assert (frame["sim.divergence_bound"] == np.where(point % 2 == 0, 1000.0, 0.7)).all()
    # a fault end before its start is a row with the validation error, its metrics null
    invalid = frame["faults.1.end"] <= 0.5
    assert 30 < invalid.sum() < 100
    assert frame.loc[invalid, "error"].str.contains(
        "faults\\[1\\]: end = .* must be after start = 0.5|faults\\[1\\].end = .*: must be > 0").all()
    assert frame.loc[invalid, "y1.rmse"].isna().all() and frame.loc[~invalid, "error"].isna().all()
    # the 0.7 bound: every valid run of it diverged, early; none of the others
    tight = (frame["sim.divergence_bound"] == 0.7) & ~invalid
    assert frame.loc[tight, "diverged_at"].between(0.0, 0.5).all() and not frame.loc[tight, "bounded"].any()
    assert frame.loc[~tight & ~invalid, "bounded"].all() and frame.loc[~tight & ~invalid, "diverged_at"].isna().all()
    # DAFFTTC runs have eps_hat_final, PID runs do not (columns united by name)
    daffttc = frame["controller"] == "daffttc-tanh"
    assert frame.loc[daffttc & ~invalid, "u1.eps_hat_final"].notna().all()
    assert frame.loc[~daffttc, "u1.eps_hat_final"].isna().all()
    manifest = read_manifest(out)
    assert manifest["complete"] and manifest["chunks_done"] == [[0, RUNS // 16 - 1]]
    assert manifest["versions"]["fuzzyftc"] == fuzzyftc.__version__


def test_rows_equal_single_runs_and_campaign_scenario_reruns(reference, tmp_path):
    out, frame = reference
    metric_columns = [c for c in frame.columns if c.startswith(("y1.", "y2.", "u1.", "u2."))]
    valid = frame[frame["error"].isna()]
    picks = [int(valid[valid["controller"] == "pid-80"]["run"].iloc[3]),
             int(valid[valid["bounded"] == False]["run"].iloc[0]),  # noqa: E712 (a diverged run)
             int(valid["run"].iloc[-1])]
    for run in picks:
        res = runner.invoke(app, ["campaign", "scenario", str(out), str(run)])
        assert res.exit_code == 0, res.output
        toml = tmp_path / f"run{run}.toml"
        toml.write_text(res.stdout)
        row = frame.loc[frame["run"] == run].iloc[0]
        res = runner.invoke(app, ["run", str(toml), "--out", str(tmp_path / f"run{run}")])
        assert res.exit_code == (0 if row["bounded"] else 3), res.output
        metrics = json.loads((tmp_path / f"run{run}" / "metrics.json").read_text())
        assert metrics["bounded"] == bool(row["bounded"])
        for column in metric_columns:
            group, name = column.split(".")
            expected = metrics["outputs" if group[0] == "y" else "inputs"][group].get(name)
            value = row[column]
            if expected is None:  # JSON writes inf and nan as null
                assert pd.isna(value) or not np.isfinite(value), column
            else:
                assert value == expected, (run, column, value, expected)  # bit-identical
    bad = int(frame.loc[frame["error"].notna(), "run"].iloc[0])
    res = runner.invoke(app, ["campaign", "scenario", str(out), str(bad)])
    assert res.exit_code == EXIT_BAD_INPUT and ("must be after start" in res.output or "must be > 0" in res.output)
    res = runner.invoke(app, ["campaign", "scenario", str(out), str(RUNS)])
    assert res.exit_code == EXIT_BAD_INPUT and "runs 0 to 799" in res.output


def test_one_worker_and_another_chunk_size_give_the_same_rows(reference, tmp_path):
    _, expected = reference
    for workers, chunk in (("1", 16), ("2", 50)):
        folder = tmp_path / f"w{workers}c{chunk}"
        folder.mkdir()
        res = run_cli("campaign", "run", str(write_campaign(folder, chunk)), "--out", str(folder / "out"),
                      "--workers", workers, "--no-report")
        assert res.returncode == 0, res.stderr[-3000:]
        assert len(list((folder / "out" / "results").glob("part-*.parquet"))) == -(-RUNS // chunk)
        pd.testing.assert_frame_equal(load_results(folder / "out"), expected, check_exact=True)


def test_sigkill_midway_and_a_corrupted_part_then_resume_equals_an_uninterrupted_run(reference, tmp_path):
    _, expected = reference
    campaign = write_campaign(tmp_path)
    out = tmp_path / "out"
    args = [*FUZZYFTC, "campaign", "run", str(campaign), "--out", str(out), "--workers", "2", "--no-report"]
    process = subprocess.Popen(args, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True,
                               start_new_session=True)
    wait_for_parts(out, 5, process)
    os.kill(process.pid, signal.SIGKILL)
    process.wait(timeout=30)
    wait_gone(process.pid)
    kept = {p.name: (p.stat().st_ino, p.stat().st_mtime_ns) for p in (out / "results").glob("part-*.parquet")}
    assert 5 <= len(kept) < RUNS // 16, len(kept)  # killed midway
    corrupted = sorted(kept)[1]  # a part damaged after the kill: truncated
    (out / "results" / corrupted).write_bytes((out / "results" / corrupted).read_bytes()[:1000])
    del kept[corrupted]
    res = run_cli("campaign", "run", str(campaign), "--out", str(out), "--workers", "2", "--resume", "--no-report")
    assert res.returncode == 0, res.stderr[-3000:]
    assert f"results/{corrupted} does not verify" in " ".join(res.stderr.split())
    assert f"chunk {int(corrupted[5:11])} runs again" in " ".join(res.stderr.split())
    assert f"resuming: {16 * len(kept):,} runs already done" in res.stdout
    assert f"{RUNS - 16 * len(kept):,} runs in" in res.stdout  # only the missing chunks and the damaged one ran
    for name, stamp in kept.items():  # the parts written before the kill were not rewritten
        path = out / "results" / name
        assert (path.stat().st_ino, path.stat().st_mtime_ns) == stamp
    assert not list((out / "results").glob(".*.tmp"))
    pd.testing.assert_frame_equal(load_results(out), expected, check_exact=True)
    assert read_manifest(out)["complete"]
    # again: nothing left to do; a changed campaign file is refused
    res = run_cli("campaign", "run", str(campaign), "--out", str(out), "--resume", "--no-report")
    assert res.returncode == 0 and "nothing to run" in res.stdout
    campaign.write_text(campaign.read_text().replace("values = [1.0, 4.0]", "values = [1.0, 5.0]"))
    res = runner.invoke(app, ["campaign", "run", str(campaign), "--out", str(out), "--resume"])
    assert res.exit_code == EXIT_BAD_INPUT
    assert "holds another campaign" in res.output and "campaign.grid[0].values[1]" in res.output


def test_existing_cluster_with_a_worker_killed_midway(reference, tmp_path):
    _, expected = reference
    scheduler_file = tmp_path / "scheduler.json"
    logs = tmp_path / "logs"
    logs.mkdir()
    started = []

    def start(name, *args):
        process = subprocess.Popen([str(BIN / "dask"), *args], stdout=open(logs / f"{name}.out", "w"),
                                   stderr=subprocess.STDOUT, start_new_session=True, cwd=tmp_path)
        started.append(process)
        return process

    try:
        start("scheduler", "scheduler", "--host", "127.0.0.1", "--port", "0", "--no-dashboard",
              "--scheduler-file", str(scheduler_file))
        deadline = time.monotonic() + 60
        while not scheduler_file.exists() and time.monotonic() < deadline:
            time.sleep(0.1)
        address = json.loads(scheduler_file.read_text())["address"]
        assert address.startswith("tcp://127.0.0.1:")
        workers = [start(f"worker{j}", "worker", "--scheduler-file", str(scheduler_file), "--nthreads", "1",
                         "--no-nanny", "--no-dashboard", "--host", "127.0.0.1") for j in range(2)]
        out = tmp_path / "out"
        campaign = subprocess.Popen([*FUZZYFTC, "campaign", "run", str(write_campaign(tmp_path)), "--out", str(out),
                                     "--scheduler", address, "--workers", "2", "--no-report"],
                                    stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
        wait_for_parts(out, 5, campaign)
        os.kill(workers[0].pid, signal.SIGKILL)
        parts_at_kill = len(list((out / "results").glob("part-*.parquet")))
        stdout, stderr = campaign.communicate(timeout=300)
        assert campaign.returncode == 0, stderr[-3000:]
        assert workers[0].wait(timeout=10) == -signal.SIGKILL and workers[1].poll() is None
        assert parts_at_kill < RUNS // 16  # the kill came before the end
        pd.testing.assert_frame_equal(load_results(out), expected, check_exact=True)
    finally:
        for process in started:
            if process.poll() is None:
                process.terminate()
        for process in started:
            try:
                process.wait(timeout=20)
            except subprocess.TimeoutExpired:
                process.kill()


def test_report_shows_rates_bands_heat_maps_and_reproducible_worst_runs(reference):
    out, frame = reference
    res = runner.invoke(app, ["campaign", "report", str(out)])
    assert res.exit_code == 0, res.output
    html = (out / "report.html").read_text()
    diverged = int(frame["diverged_at"].notna().sum())
    raised = int(frame["error"].notna().sum())
    assert f"{diverged:,} ({100 * diverged / RUNS:.1f} %)" in html
    assert f"Runs that raised: {raised:,}" in html and f"Runs that diverged (earliest first): {diverged:,}" in html
    for axis in ("faults.0.value", "sim.divergence_bound", "faults.1.end"):
        assert f"<h3>{axis}</h3>" in html
    # three axes; the two non-controller grid axes, once per controller; recovery: three axes x two outputs
    assert html.count("<img") == 3 + 2 + 3 * 2
    # recovered is a yes or no in every part, also in chunks where no run defined it (it was a
    # float there, and the rates of never recovering and these maps were left out)
    assert "never recovered (y1)" in html and "never recovered (y2)" in html
    assert "<h2>Recovery after the fault</h2>" in html and html.count('alt="recovery of y') == 3 * 2
    # the worst completed run by the headline metric, with its command
    completed = frame[frame["bounded"] == True]  # noqa: E712
    worst = int(completed.sort_values(["y1.rmse_after_fault", "run"], ascending=[False, True])["run"].iloc[0])
    assert f"fuzzyftc campaign scenario {out} {worst} &gt; run.toml &amp;&amp; fuzzyftc run run.toml" in html
    # the divergence rate of a cell, from DuckDB, against pandas
    cell = frame[(frame["controller"] == "pid-80") & (frame["sim.divergence_bound"] == 0.7)]
    rate = cell["diverged_at"].notna().mean()
    assert f"{100 * rate:.1f} %" in html


def test_the_recovery_maps_count_what_pandas_counts(reference):
    """The recovery heat maps' cells (share of completed runs that recovered, median recovery time
    of those that did), from DuckDB, against the same numbers from the rows with pandas."""
    import duckdb

    from fuzzyftc.campaigns.report import _Campaign

    out, frame = reference
    with duckdb.connect() as con:
        cells = _Campaign(out, con).recovery("faults.0.value", "numeric")
    assert len(cells) == 2 * 2  # two biases x two controllers
    for cell in cells.to_dict("records"):
        runs = frame[(frame["faults.0.value"] == cell["x"]) & (frame["controller"] == cell["g"])]
        runs = runs[runs["bounded"] == True]  # noqa: E712
        for output in ("y1", "y2"):
            defined = runs[runs[f"{output}.recovered"].notna()]
            recovered = defined[defined[f"{output}.recovered"] == True]  # noqa: E712
            assert len(defined) > 0 and cell[f"share|{output}"] == pytest.approx(len(recovered) / len(defined))
            if len(recovered):
                assert cell[f"median|{output}"] == pytest.approx(recovered[f"{output}.recovery_time"].median())
            else:
                assert math.isnan(cell[f"median|{output}"])


def test_grid_point_copies_equal_validated_runs(tmp_path):
    path = tmp_path / "c.toml"
    path.write_text(CAMPAIGN.format(chunk=8).split("[[campaign.random]]")[0])  # no random axis
    plan = load_plan(path)
    for run in (0, 1, 57, 399):
        point = plan.run_point(run)
        assert plan.scenario(point) == validate_scenario(plan.raw_scenario(point))
        assert plan.scenario(point).seed == point.seed and plan.scenario(point).name == f"test-run-{run}"


def test_a_run_that_raises_is_a_row_with_its_error(tmp_path, monkeypatch):
    import fuzzyftc.simulation as simulation
    from fuzzyftc.campaigns.tasks import simulate_chunk

    plan = load_plan(write_campaign(tmp_path, chunk=8))
    clean = simulate_chunk(plan, 1).to_pandas()
    real = simulation.simulate_batch

    def failing(scenarios, **kwargs):
        if any(s.name == "test-run-10" for s in scenarios):
            raise RuntimeError("the user's plant raised")
        return real(scenarios, **kwargs)

    monkeypatch.setattr(simulation, "simulate_batch", failing)
    rows = simulate_chunk(plan, 1).to_pandas()
    assert len(rows) == 8
    assert rows.loc[rows["run"] == 10, "error"].tolist() == ["RuntimeError: the user's plant raised"]
    others = rows["run"] != 10
    pd.testing.assert_frame_equal(rows[others].reset_index(drop=True), clean[others].reset_index(drop=True))


@pytest.mark.parametrize("text, message", [
    ("[campaign]\nbase = 'paper-case3'\nreplication = 3\n", "unknown key 'campaign.replication'; allowed here: name"),
    ("[campaign]\nseed = 1\n", "campaign.base: required key missing"),
    ("[campaign]\nbase = 'paper-case3'\nreplications = 0\n", "campaign.replications = 0: Input should be greater"),
    ("[campaign]\nbase = 'paper-case3'\n[[campaign.grid]]\nkey = 'sim.T'\nstart = 1.0\n",
     "sim.T: give 'values', or all of 'start', 'stop' and 'num'"),
    ("[campaign]\nbase = 'paper-case3'\n[[campaign.grid]]\nkey = 'sim.T'\nvalues = [1.0]\nstep = 2\n",
     "unknown key 'campaign.grid[0].step'"),
    ("[campaign]\nbase = 'paper-case3'\n[[campaign.random]]\nkey = 'sim.T'\ndistribution = 'gamma'\n",
     "campaign.random[0].distribution = 'gamma': Input should be 'uniform', 'normal', 'loguniform' or 'choice'"),
    ("[campaign]\nbase = 'paper-case3'\n[[campaign.random]]\nkey = 'faults.0.value'\ndistribution = 'normal'\n"
     "mean = 1.0\n", "faults.0.value: a normal draw needs 'std'"),
    ("[campaign]\nbase = 'paper-case3'\n[[campaign.random]]\nkey = 'seed'\ndistribution = 'choice'\nvalues = [1]\n",
     "key 'seed' is not allowed"),
    ("[campaign]\nbase = 'paper-case3'\n[[campaign.grid]]\nkey = 'faults.0.value'\nvalues = [1.0, 'big']\n",
     "campaign.grid[0] (faults.0.value = 'big'): faults[0].value = 'big': expected a number"),
    ("[campaign]\nbase = 'paper-case3'\n[[campaign.grid]]\nkey = 'faults.7.value'\nvalues = [1.0]\n",
     "override faults.7: index '7' out of range (0 to 3)"),
    ("[campaign]\nbase = 'paper-case3'\n[[campaign.grid]]\nkey = 'controller.gama'\nvalues = [1.0]\n",
     "unknown key 'controller.gama' of controller kind 'daffttc'"),
    ("[campaign]\nbase = 'no-such-preset'\n", "campaign.base = 'no-such-preset': 'no-such-preset': no such preset"),
])
def test_bad_campaign_files_are_refused_naming_the_key(tmp_path, text, message):
    path = tmp_path / "bad.toml"
    path.write_text(text)
    res = runner.invoke(app, ["campaign", "run", str(path), "--out", str(tmp_path / "out")])
    assert res.exit_code == EXIT_BAD_INPUT, res.output
    assert message in " ".join(res.output.split()), res.output
    assert not (tmp_path / "out").exists()


def test_an_existing_results_folder_needs_resume(reference):
    out, _ = reference
    campaign = out.parent / "campaign.toml"
    res = runner.invoke(app, ["campaign", "run", str(campaign), "--out", str(out)])
    assert res.exit_code == EXIT_BAD_INPUT and "already holds a campaign" in res.output


def test_the_example_campaign_plans_1000_runs():
    plan = load_plan(Path(__file__).parent.parent / "examples" / "campaign.toml")
    assert plan.n_runs == 1000 and plan.n_chunks == 40
    assert plan.axis_keys == ["faults.0.value", "controller.kind", "faults.0.start"]
    starts = [plan.run_point(i).values["faults.0.start"] for i in range(0, 1000, 37)]
    assert all(3.0 <= s < 8.0 for s in starts) and len(set(starts)) == len(starts)


# -- the Dask cluster: scheduler addresses, the local dashboard, Ctrl-C (campaigns.cluster) ----------
def one_line_on_stderr(stderr: str) -> str:
    lines = stderr.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith("error: ") and "Traceback" not in stderr, stderr[-3000:]
    return lines[0]


SMALL_CAMPAIGN = '[campaign]\nbase = "paper-case1"\nseed = 1\nreplications = 2\nset = { "sim.T" = 0.5 }\n'


@pytest.mark.parametrize("address", ["bogus", "tcp://", "inproc://x", "ucx://host:8786", "http://host:8786",
                                     "tcp://host:99999", "tcp://:8786", "tcp://host:port"])
def test_a_scheduler_address_that_cannot_be_one_is_one_line_and_exit_2(tmp_path, address):
    """Before: Dask's tracebacks (ValueError, TypeError) and exit 1; now refused as the option is
    read, before any folder is made, for the three commands that take it."""
    campaign = tmp_path / "c.toml"
    campaign.write_text(SMALL_CAMPAIGN)
    for args in (["campaign", "run", str(campaign)], ["tune", str(ROOT / "examples" / "tune_pd_lqr.toml")],
                 ["study", str(ROOT / "studies" / "default.toml"), "--quick"]):
        res = runner.invoke(app, [*args, "--out", str(tmp_path / "out"), "--scheduler", address])
        assert res.exit_code == EXIT_BAD_INPUT, (args, res.output)
        lines = res.output.strip().splitlines()
        assert len(lines) == 1 and lines[0].startswith(f"error: --scheduler {address!r}: "), res.output
        assert "tcp://HOST:PORT" in lines[0]
        assert not (tmp_path / "out").exists()


def _listen(reply: bytes | None = None):
    """A socket on a free port of this machine that accepts every connection and then sends
    ``reply`` and closes it, or (None) stays silent; returns ``(address, stop)``."""
    server = socket.socket()
    server.bind(("127.0.0.1", 0))
    server.listen(16)
    accepted = []

    def serve():
        while True:
            try:
                connection, _ = server.accept()
            except OSError:  # closed by stop()
                return
            accepted.append(connection)
            if reply is not None:
                connection.sendall(reply)
                connection.close()

    threading.Thread(target=serve, daemon=True).start()

    def stop():
        server.close()
        for connection in accepted:
            connection.close()

    return f"tcp://127.0.0.1:{server.getsockname()[1]}", stop


@pytest.mark.parametrize("reply, message", [
    (None, "no answer from a Dask scheduler within 2 s (distributed.comm.timeouts.connect)"),
    (b"HTTP/1.1 400 Bad Request\r\nContent-Length: 0\r\n\r\n", "tcp://127.0.0.1:"),
])
def test_a_scheduler_that_is_silent_or_not_dask_is_one_line_within_the_timeout(tmp_path, reply, message):
    """An address that accepts and says nothing hung `campaign run` for ever (Dask's client waits
    for the handshake without a limit); now it is one line once Dask's connect timeout is over."""
    address, stop = _listen(reply)
    campaign = tmp_path / "c.toml"
    campaign.write_text(SMALL_CAMPAIGN)
    try:
        res = subprocess.run([*FUZZYFTC, "campaign", "run", str(campaign), "--out", str(tmp_path / "out"),
                              "--scheduler", address], capture_output=True, text=True, timeout=120,
                             env={**os.environ, "DASK_DISTRIBUTED__COMM__TIMEOUTS__CONNECT": "2s"})
    finally:
        stop()
    assert res.returncode == EXIT_BAD_INPUT, res.stderr[-3000:]
    line = one_line_on_stderr(res.stderr)
    assert line.startswith(f"error: --scheduler {address}: ") and message in line, line


def test_the_local_dashboard_listens_on_this_machine_only_on_a_free_port(recwarn):
    """Before: ``dashboard_address=":8787"``, every interface, and Dask's "Port 8787 is already in
    use" warning whenever another cluster had it (held here, if it is free)."""
    import psutil

    from fuzzyftc.campaigns.cluster import dask_client

    holder = socket.socket()
    try:
        holder.bind(("", 8787))
        holder.listen(1)
    except OSError:  # another cluster has it: in use all the same
        pass
    try:
        with dask_client(workers=1) as client:
            link = client.dashboard_link
            port = int(link.split(":")[2].split("/")[0])
            listening = [c.laddr for c in psutil.Process().net_connections(kind="inet")
                         if c.status == psutil.CONN_LISTEN and c.laddr.port == port]
    finally:
        holder.close()
    assert link.startswith("http://127.0.0.1:") and port != 8787
    assert listening and all(address.ip == "127.0.0.1" for address in listening), listening
    assert not [w for w in recwarn if "already in use" in str(w.message)]


def test_dashboard_none_serves_no_dashboard_and_a_bad_address_is_one_line(tmp_path, recwarn):
    import urllib.error
    import urllib.request

    from fuzzyftc.campaigns import RunEvaluator

    with RunEvaluator(workers=1, dashboard=None) as evaluator:
        assert evaluator.dashboard is None
        with pytest.raises(urllib.error.HTTPError, match="404"):  # the scheduler's health routes only
            urllib.request.urlopen(evaluator.client.dashboard_link, timeout=30)
    assert not [w for w in recwarn if "already in use" in str(w.message)]
    res = runner.invoke(app, ["campaign", "run", str(tmp_path / "c.toml"), "--dashboard", "nowhere"])
    assert res.exit_code == EXIT_BAD_INPUT and res.output.startswith("error: --dashboard 'nowhere': expected HOST:PORT")


# Ctrl-C as in a terminal, to the whole process group (the command and its Dask workers); SIGINT set
# to Python's handler first, as a test runner's worker may start its children with SIGINT ignored
INTERRUPTIBLE = [sys.executable, "-c", "import signal; signal.signal(signal.SIGINT, signal.default_int_handler); "
                 "from fuzzyftc.cli import main; main()"]


@pytest.mark.parametrize("command", ["campaign", "tune", "study"])
def test_ctrl_c_is_one_line_and_exit_130_without_the_workers_tracebacks(tmp_path, command):
    """Each Dask worker printed a KeyboardInterrupt traceback of about 30 lines, and `campaign run`
    exited 1; now the workers ignore SIGINT, the command stops its cluster and prints one line."""
    out = tmp_path / "out"
    if command == "campaign":
        path = tmp_path / "long.toml"
        path.write_text('[campaign]\nbase = "paper-case3"\nseed = 1\nreplications = 40\nchunk = 1\n'
                        'set = { "sim.T" = 400.0 }\n')
        args, started = ["campaign", "run", str(path), "--no-report"], lambda: list(out.glob("results/part-*"))
    elif command == "tune":
        args, started = ["tune", str(ROOT / "examples" / "tune_pd_lqr.toml")], lambda: (out / "tuning.db").exists()
    else:
        args, started = ["study", str(ROOT / "studies" / "default.toml"), "--quick"], lambda: (out / "study.db").exists()
    process = subprocess.Popen([*INTERRUPTIBLE, *args, "--out", str(out), "--workers", "2"], stdout=subprocess.PIPE,
                               stderr=subprocess.PIPE, text=True, start_new_session=True)
    try:
        deadline = time.monotonic() + 300
        while not started():
            assert process.poll() is None, process.communicate()[1][-3000:]
            assert time.monotonic() < deadline, "the command never started its runs"
            time.sleep(0.05)
        time.sleep(0.5)  # runs in flight on the workers
        os.killpg(process.pid, signal.SIGINT)
        _, stderr = process.communicate(timeout=120)
    finally:
        if process.poll() is None:
            os.killpg(process.pid, signal.SIGKILL)
    wait_gone(process.pid)
    assert process.returncode == 130, stderr[-3000:]
    assert one_line_on_stderr(stderr).startswith("error: interrupted")

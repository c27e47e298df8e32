"""Tuning and studies: tuning finds the closed-form optimum of PD control of a double integrator (the
LQR gains, checked against SciPy's Riccati solution); resume continues the trial count in the same
database; every sampler runs behind the one command; a study with the same seed gives the same
ranking; every controller receives the same number of simulated runs (counted as they are sent);
the test set shares no scenario with the training set; the shipped studies run with --quick; bad
input exits 2 naming the key."""

import copy
import json
import math
import subprocess
import sys
from collections import Counter
from pathlib import Path

import numpy as np
import pytest
from scipy.linalg import solve_continuous_are
from typer.testing import CliRunner

from fuzzyftc.campaigns import RunEvaluator
from fuzzyftc.cli import EXIT_BAD_INPUT, app
from fuzzyftc.study import plan_study, ranking, read_study_file, run_study, scenario_identity
from fuzzyftc.tuning import TuningError, completed_trials, load_problem, run_tuning, select_trial, write_outputs
from fuzzyftc.tuning.files import read_base

ROOT = Path(__file__).resolve().parents[1]
EXAMPLES = ROOT / "examples"
STUDIES = ROOT / "studies"
FUZZYFTC = [str(Path(sys.executable).parent / "fuzzyftc")]
RHO = 0.25  # the control weight of examples/tune_pd_lqr.toml
runner = CliRunner()


@pytest.fixture(scope="module")
def evaluator():
    with RunEvaluator(workers=2, chunk=8) as shared:
        yield shared


def cli(*args, timeout=300):
    return subprocess.run([*FUZZYFTC, *args], capture_output=True, text=True, timeout=timeout)


def test_the_closed_form_is_the_riccati_solution():
    """For y'' = u and J = int e^2 + rho u^2 dt, the optimal feedback is u = -K x with
    K = [1/sqrt(rho), sqrt(2) rho^(-1/4)] and J* = x0^T P x0 = sqrt(2) rho^(1/4) for a unit step."""
    for rho in (0.01, RHO, 4.0):
        P = solve_continuous_are(np.array([[0.0, 1.0], [0.0, 0.0]]), np.array([[0.0], [1.0]]),
                                 np.diag([1.0, 0.0]), np.array([[rho]]))
        K = (P[1] / rho)
        np.testing.assert_allclose(K, [1 / math.sqrt(rho), math.sqrt(2) * rho ** -0.25], rtol=1e-9)
        assert P[0, 0] == pytest.approx(math.sqrt(2) * rho ** 0.25, rel=1e-9)


def test_tuning_finds_the_lqr_gains(evaluator, tmp_path):
    """CMA-ES over log(kp), log(kd) in [0.1, 50]: within 5 % of kp = kd = 2, and J within 1 % of
    J* = 1 (what is left is the 2 ms derivative filter and the sampled integral); the simulated
    J of the analytic gains is within 0.5 % of J*, so the objective is the closed form's."""
    problem, spec = load_problem(EXAMPLES / "tune_pd_lqr.toml")
    study = run_tuning(problem, f"sqlite:///{tmp_path / 'lqr.db'}", evaluator, spec.trials)
    best = select_trial(study)
    kp, kd = 1 / math.sqrt(RHO), math.sqrt(2) * RHO ** -0.25
    j_star = math.sqrt(2) * RHO ** 0.25
    assert best.params["controller.kp"] == pytest.approx(kp, rel=0.05)
    assert best.params["controller.kd"] == pytest.approx(kd, rel=0.05)
    assert best.values[0] == pytest.approx(j_star, rel=0.01)
    assert best.values[0] >= j_star * 0.999  # nothing beats the optimum (beyond the sampling's 0.1 %)
    rows = evaluator.evaluate(problem.candidate_runs({"controller.kp": kp, "controller.kd": kd}))
    assert problem.scores(rows)[0][0] == pytest.approx(j_star, rel=0.005)


def test_resume_continues_the_trial_count(evaluator, tmp_path):
    problem, _ = load_problem(EXAMPLES / "tune_pd_lqr.toml")
    problem.options = problem.options.model_copy(update={"sampler": "tpe"})
    storage = f"sqlite:///{tmp_path / 'resume.db'}"
    first = run_tuning(problem, storage, evaluator, 8)
    assert len(completed_trials(first)) == 8
    with pytest.raises(TuningError, match="--resume"):
        run_tuning(problem, storage, evaluator, 16)
    resumed = run_tuning(problem, storage, evaluator, 16, resume=True)
    assert sorted(t.number for t in completed_trials(resumed)) == list(range(16))
    other = copy.copy(problem)
    other.parameters = problem.parameters[:1]  # another problem under the same name: refused
    with pytest.raises(TuningError, match="another problem"):
        run_tuning(other, storage, evaluator, 20, resume=True)


def lqr_file(tmp_path, *edits) -> Path:
    """examples/tune_pd_lqr.toml with ``edits`` applied, its base an absolute path, in ``tmp_path``."""
    text = (EXAMPLES / "tune_pd_lqr.toml").read_text().replace('base = "double_integrator_step.toml"',
                                                               f'base = "{EXAMPLES / "double_integrator_step.toml"}"')
    for old, new in edits:
        text = text.replace(old, new, 1)
    path = tmp_path / "tune.toml"
    path.write_text(text)
    return path


def test_cli_tunes_with_pso_resumes_and_writes_a_runnable_best(tmp_path):
    path = lqr_file(tmp_path, ('sampler = "cmaes"', 'sampler = "pso"'), ("trials = 96", "trials = 16"))
    done = cli("tune", str(path), "--out", str(tmp_path / "pso"), "--workers", "1")
    assert done.returncode == 0, done.stderr
    assert cli("run", str(tmp_path / "pso" / "best.toml"), "--out", str(tmp_path / "run")).returncode == 0
    again = cli("tune", str(path), "--out", str(tmp_path / "pso"), "--workers", "1", "--resume", "--trials", "24")
    assert again.returncode == 0, again.stderr
    assert (tmp_path / "pso" / "trials.csv").read_text().count("COMPLETE") == 24


def test_nsga2_writes_the_pareto_front(evaluator, tmp_path):
    """Two objectives (J and the peak command): every trial of pareto.csv is non-dominated."""
    path = lqr_file(tmp_path, ('sampler = "cmaes"', 'sampler = "nsga2"\npopulation = 8'), ("trials = 96", "trials = 16"),
                    ("[[tune.monitors]]", "[[tune.objectives]]"))
    problem, spec = load_problem(path)
    study = run_tuning(problem, f"sqlite:///{tmp_path / 'nsga.db'}", evaluator, spec.trials)
    write_outputs(problem, study, tmp_path)
    import pandas as pd

    front = pd.read_csv(tmp_path / "pareto.csv")[["J", "max(u1.u_peak)"]].to_numpy()
    trials = pd.read_csv(tmp_path / "trials.csv")[["J", "max(u1.u_peak)"]].to_numpy()
    assert len(front) >= 1
    for point in front:
        assert not any(((other <= point).all() and (other < point).any()) for other in trials)


@pytest.mark.parametrize("edit, message", [
    (("low = 0.1", "low = 60.0"), "controller.kp: low = 60 must be < high = 50"),
    (('key = "controller.kp"', 'key = "controller.kq"'), "kq"),
    (('metric = "y1.rmse"', 'metric = "y1.rmsx"'), "y1.rmsx"),
    (("trials = 96", "trials = 0"), "tune.trials = 0"),
    (('sampler = "cmaes"', 'sampler = "annealing"'), "tune.sampler = 'annealing'"),
])
def test_bad_tuning_files_exit_2_naming_the_key(tmp_path, edit, message):
    done = runner.invoke(app, ["tune", str(lqr_file(tmp_path, edit)), "--out", str(tmp_path / "out")])
    assert done.exit_code == EXIT_BAD_INPUT, done.output
    assert message in " ".join(done.output.split()), done.output
    assert not (tmp_path / "out").exists()


@pytest.mark.parametrize("command", ["tune", "study"])
def test_a_storage_that_cannot_be_opened_is_one_line(tmp_path, command):
    """SQLAlchemy's message goes on with a line of its documentation's address (and, for some
    errors, the statement): before, three lines on the terminal; now its first line."""
    storage = f"sqlite:///{tmp_path / 'no-such-folder' / 'x.db'}"
    file = EXAMPLES / "tune_pd_lqr.toml" if command == "tune" else STUDIES / "default.toml"
    done = cli(command, str(file), "--out", str(tmp_path / "out"), "--storage", storage, "--workers", "1",
               *(["--quick"] if command == "study" else []))
    assert done.returncode == EXIT_BAD_INPUT, done.stderr
    lines = done.stderr.strip().splitlines()
    assert len(lines) == 1, done.stderr
    assert lines[0] == (f"error: storage {storage}: cannot be opened: OperationalError: (sqlite3.OperationalError) "
                        "unable to open database file")


SMALL_STUDY = """
[study]
name = "small"
base = "paper-case3"
set = { "actuator.limit" = 50.0, "sim.T" = 8.0 }
budget = 24
batch = 4
seed = 7
[[study.objectives]]
metric = "rmse"
[[study.monitors]]
metric = "chattering"
[[study.controllers]]
name = "pid"
set = { "controller.kind" = "pid" }
parameters = [{ key = "controller.kp", low = 10.0, high = 1000.0, log = true }, { key = "controller.kd", low = 1.0, high = 100.0, log = true }]
[[study.controllers]]
name = "smc"
set = { "controller.kind" = "smc" }
parameters = [{ key = "controller.gain", low = 1.0, high = 50.0, log = true }]
[[study.train]]
name = "bias-3"
set = { "faults.0.value" = 3.0 }
seeds = [1, 2]
[[study.train]]
name = "bias-1"
set = { "faults.0.value" = 1.0 }
seeds = [1]
[[study.test]]
name = "bias-5"
set = { "faults.0.value" = 5.0 }
seeds = [3, 4]
magnitude = 5.0
[[study.test]]
name = "bias-3-other-seeds"
set = { "faults.0.value" = 3.0 }
seeds = [3, 4]
magnitude = 3.0
"""


def small_plan(tmp_path, text=SMALL_STUDY):
    path = tmp_path / "small.toml"
    path.write_text(text)
    return plan_study(read_study_file(path), tmp_path, str(path))


def test_same_study_same_seed_same_ranking_and_equal_runs(evaluator, tmp_path, monkeypatch):
    """Two runs of one study: the same tuned parameters and the same ranking; every simulated run
    is counted as it is sent to the engine, by controller kind: each controller got the same
    number for tuning (trials x training runs) and the same for testing."""
    sent = Counter()
    evaluate = RunEvaluator.evaluate

    def counting(self, raws, measure=None):
        sent.update(raw["controller"]["kind"] for raw in raws)
        return evaluate(self, raws, measure)

    monkeypatch.setattr(RunEvaluator, "evaluate", counting)
    plan = small_plan(tmp_path)
    assert plan.trials == 8 and plan.train_runs == 3 and len(plan.test_runs) == 4
    first = run_study(plan, f"sqlite:///{tmp_path / 'a.db'}", evaluator)
    assert sent == {"pid": 8 * 3 + 4, "smc": 8 * 3 + 4}
    assert first.tuning_runs == {"pid": 24, "smc": 24}
    second = run_study(small_plan(tmp_path), f"sqlite:///{tmp_path / 'b.db'}", evaluator)
    assert first.best == second.best
    a, b = ranking(first.test_rows, "rmse", 7), ranking(second.test_rows, "rmse", 7)
    assert list(a["controller"]) == list(b["controller"])
    np.testing.assert_array_equal(a["rmse"].to_numpy(), b["rmse"].to_numpy())


def test_the_test_set_shares_no_scenario_with_the_training_set(tmp_path):
    spec = read_study_file(STUDIES / "default.toml")
    plan = plan_study(spec, STUDIES, "default")
    _, base = read_base(spec.base, STUDIES, "default")
    from fuzzyftc.tuning.files import expand_sets
    from fuzzyftc.scenarios.loader import apply_overrides

    shared = apply_overrides(copy.deepcopy(base), dict(spec.set))
    train = {scenario_identity(raw, "train") for raw in expand_sets(shared, spec.train, "train")}
    test = {scenario_identity(run.raw, "test") for run in plan.test_runs}
    assert len(train) == 4 and len(test) == len(plan.test_runs) == 60
    assert not train & test
    # a test set that repeats a training run (same fault and seed, the value written another way) is refused
    leaky = SMALL_STUDY.replace('set = { "faults.0.value" = 5.0 }\nseeds = [3, 4]', 'set = { "faults.0.value" = 1 }\nseeds = [1]')
    with pytest.raises(TuningError, match="test run 'bias-5-seed-1' is the training run 'bias-1-seed-1'"):
        small_plan(tmp_path, leaky)


@pytest.mark.parametrize("edit, message", [
    (("budget = 24", "budget = 2"), "study.budget = 2: below the 3 training runs"),
    (('name = "smc"', 'name = "pid"'), "study.controllers: names must be distinct"),
    (('metric = "chattering"', 'metric = "chatter"'), "'chatter'"),
    (('{ key = "controller.gain", low = 1.0', '{ key = "controller.gain", low = 100.0'), "low = 100 must be < high = 50"),
])
def test_bad_study_files_exit_2_naming_the_key(tmp_path, edit, message):
    path = tmp_path / "bad.toml"
    path.write_text(SMALL_STUDY.replace(*edit, 1))
    done = runner.invoke(app, ["study", str(path), "--out", str(tmp_path / "out")])
    assert done.exit_code == EXIT_BAD_INPUT, done.output
    assert message in " ".join(done.output.split()), done.output


def test_default_study_quick(tmp_path):
    out = tmp_path / "study"
    done = cli("study", str(STUDIES / "default.toml"), "--out", str(out), "--quick", "--workers", "2")
    assert done.returncode == 0, done.stderr
    summary = json.loads((out / "summary.json").read_text())
    runs = summary["simulated_runs"]
    assert len({(v["tuning"], v["test"]) for v in runs.values()}) == 1  # the same for every controller
    assert runs["pid"] == {"tuning": 32, "test": 4}
    assert [r["rank"] for r in summary["ranking"]] == [1, 2, 3, 4, 5]
    leader = summary["ranking"][0]["controller"]
    assert summary["verdict"][0].startswith(f"{leader} ranks first")
    html = (out / "report.html").read_text()
    assert html.count("data:image/png;base64,") == 3 and "Verdict" in html
    assert cli("run", str(out / "best" / f"{leader}.toml"), "--out", str(tmp_path / "run")).returncode == 0


def test_claims_study_quick(tmp_path):
    out = tmp_path / "claims"
    done = cli("study", str(STUDIES / "claims.toml"), "--out", str(out), "--quick", "--workers", "2")
    assert done.returncode == 0, done.stderr
    summary = json.loads((out / "summary.json").read_text())
    assert summary["trials"] == 16 and len(summary["checks"]) == 16
    assert summary["best_met"] == summary["most_met_by_a_trial"]
    assert set(summary["met_by_any"]) | set(summary["met_by_none"]) == {f"check{j:02d}" for j in range(1, 17)}
    assert set(summary["inverse_dynamics_peak"]) == {"paper-case1", "paper-case2", "paper-case3"}

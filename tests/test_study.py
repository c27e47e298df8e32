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


U_BOUND = 1.5  # the peak command the constrained LQR problem allows


def constrained_lqr_optimum(bound: float, rho: float = RHO) -> tuple[float, float, float]:
    """``(kp, kd, J)``: the optimum of ``J = int e^2 + rho u^2 dt`` for PD control of ``y'' = u``
    from a unit step, subject to ``max |u| <= bound`` below the LQR's ``kp = 1/sqrt(rho)``.

    With the loop ``y'' + kd y' + kp y = 0`` from ``(1, 0)``: ``int y^2 = (kd^2 + kp) / (2 kp kd)``,
    ``int y'^2 = kp / (2 kd)``, ``int y y' = -1/2``, so ``J = kd / (2 kp) + (1 + rho kp^2) / (2 kd)``.
    The command peaks at t = 0 with ``kp`` (the derivative filter starts at e(0): no kick), so
    the constraint is ``kp <= bound``, active below the unconstrained optimum; then
    ``dJ/dkd = 0`` gives ``kd = sqrt(kp (1 + rho kp^2))`` and ``J = kd / kp``."""
    kp = bound
    kd = math.sqrt(kp * (1 + rho * kp**2))
    return kp, kd, kd / (2 * kp) + (1 + rho * kp**2) / (2 * kd)


def test_the_constrained_closed_form():
    """J of the closed form at the LQR gains is J* = 1, and at the constrained optimum no kd does better."""
    kp, kd = 2.0, 2.0
    assert kd / (2 * kp) + (1 + RHO * kp**2) / (2 * kd) == pytest.approx(1.0)
    kp, kd, j = constrained_lqr_optimum(U_BOUND)
    for other in np.linspace(0.5 * kd, 2 * kd, 31):
        assert other / (2 * kp) + (1 + RHO * kp**2) / (2 * other) >= j - 1e-15
    assert j > 1.0


@pytest.mark.parametrize("sampler, trials", [("cmaes", 200), ("tpe", 200)])
def test_a_constraint_excludes_the_unconstrained_optimum(evaluator, tmp_path, sampler, trials):
    """The LQR problem with max |u| <= 1.5: the chosen trial is the constrained optimum of the
    closed form (CMA-ES through the penalty: gains within 3 %, J within 0.5 %; TPE with the
    constraint native: J within 1 %), never an infeasible trial,
    while the best trial ignoring the constraint is the LQR's, beyond the bound."""
    from fuzzyftc.tuning.tuner import feasible_trials, objective_values, trial_scores

    path = lqr_file(tmp_path, ('sampler = "cmaes"', f'sampler = "{sampler}"'), ("trials = 96", f"trials = {trials}"))
    path.write_text(path.read_text() + f"\n[[tune.constraints]]\nmetric = \"u1.u_peak\"\nmax = {U_BOUND}\n")
    problem, spec = load_problem(path)
    study = run_tuning(problem, f"sqlite:///{tmp_path / 'constrained.db'}", evaluator, spec.trials)
    kp, kd, j = constrained_lqr_optimum(U_BOUND)
    best = select_trial(study)
    scores = trial_scores(best)
    assert scores["violations"][0] <= 0 and scores["max(u1.u_peak) <= 1.5"] <= U_BOUND
    feasible = feasible_trials(study)
    assert best in feasible and len(feasible) < len(completed_trials(study))  # some trials were infeasible
    assert objective_values(study, best)[0] == min(objective_values(study, t)[0] for t in feasible)
    if sampler == "cmaes":
        assert best.params["controller.kp"] == pytest.approx(kp, rel=0.03)
        assert best.params["controller.kd"] == pytest.approx(kd, rel=0.03)
        assert objective_values(study, best)[0] == pytest.approx(j, rel=0.005)
    else:
        assert objective_values(study, best)[0] == pytest.approx(j, rel=0.01)
    free = select_trial(study, constrained=False)
    assert trial_scores(free)["max(u1.u_peak) <= 1.5"] > U_BOUND
    assert objective_values(study, free)[0] < j  # the unconstrained optimum J* = 1 is below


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
settling_time = 2.0
budget = 24
batch = 4
seed = 7
tuning_seeds = 2
pareto_points = 0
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
    """Two runs of one study: the same tuned parameters for every controller and tuning seed and
    the same rankings; every simulated run is counted as it is sent to the engine, by controller
    kind: each controller got the same number for tuning (tuning seeds x trials x training runs)
    and the same for testing (tuning seeds x two choices x test runs)."""
    sent = Counter()
    evaluate = RunEvaluator.evaluate

    def counting(self, raws, measure=None):
        sent.update(raw["controller"]["kind"] for raw in raws)
        return evaluate(self, raws, measure)

    monkeypatch.setattr(RunEvaluator, "evaluate", counting)
    plan = small_plan(tmp_path)
    assert plan.trials == 8 and plan.train_runs == 3 and len(plan.test_runs) == 4 and plan.seeds == [7, 8]
    first = run_study(plan, f"sqlite:///{tmp_path / 'a.db'}", evaluator)
    assert sent == {"pid": 2 * 8 * 3 + 2 * 2 * 4, "smc": 2 * 8 * 3 + 2 * 2 * 4}
    assert first.tuning_runs == {"pid": 48, "smc": 48}
    assert set(first.best["pid"]) == {7, 8} and first.best["pid"][7] != first.best["pid"][8]
    second = run_study(small_plan(tmp_path), f"sqlite:///{tmp_path / 'b.db'}", evaluator)
    assert first.best == second.best and first.unconstrained == second.unconstrained
    for tuning_seed in (7, 8):
        pick = lambda rows: rows[(rows["tuning_seed"] == tuning_seed) & (rows["choice"] == "constrained")]
        a, b = ranking(pick(first.test_rows), "rmse", 7), ranking(pick(second.test_rows), "rmse", 7)
        assert list(a["controller"]) == list(b["controller"])
        np.testing.assert_array_equal(a["rmse"].to_numpy(), b["rmse"].to_numpy())


def test_within_set_bootstrap_is_the_exact_bootstrap_distribution():
    """Two test sets of 3 and 4 runs: the 3^3 x 4^4 = 6912 resamples that keep each set's size
    are equally likely; the interval of stratified_bootstrap is their exact 2.5 % and 97.5 %
    quantiles. Resampling the 7 runs as if independent (scipy's bootstrap) mixes the sets and
    gives a wider interval."""
    import itertools

    from scipy.stats import bootstrap

    from fuzzyftc.study.stats import stratified_bootstrap

    a, b = [1.0, 2.0, 4.0], [10.0, 13.0, 11.0, 17.0]
    exact = np.array([(sum(a[i] for i in ia) + sum(b[i] for i in ib)) / 7
                      for ia in itertools.product(range(3), repeat=3) for ib in itertools.product(range(4), repeat=4)])
    mean, low, high = stratified_bootstrap(a + b, ["a"] * 3 + ["b"] * 4, seed=1, resamples=200_000)
    assert mean == pytest.approx(np.mean(a + b))
    np.testing.assert_allclose([low, high], np.quantile(exact, [0.025, 0.975]), atol=1e-12)
    naive = bootstrap((np.array(a + b),), np.mean, n_resamples=20_000, method="percentile",
                      random_state=np.random.default_rng(1)).confidence_interval
    assert naive.high - naive.low > 2 * (high - low)


def test_paired_comparison_pairs_runs_and_tests_the_differences():
    """Two controllers on two sets x 6 seeds; the other is 1.5 times the leader on every run: ratio
    1.5 with a degenerate interval, Wilcoxon p = 2 / 2^12 (all 12 differences of one sign)."""
    import pandas as pd

    from fuzzyftc.study.stats import paired_comparison

    rng = np.random.default_rng(3)
    rows = []
    for s in ("a", "b"):
        for seed in range(6):
            value = rng.uniform(1, 2)
            rows += [{"controller": "lead", "set": s, "seed": seed, "outcome": "completed", "y1.rmse": value},
                     {"controller": "other", "set": s, "seed": seed, "outcome": "completed", "y1.rmse": 1.5 * value}]
    pair = paired_comparison(pd.DataFrame(rows), "rmse", "lead", "other", seed=0)
    assert pair["pairs"] == 12 and pair["other_better"] == 0
    assert pair["ratio"] == pytest.approx(1.5) and pair["low"] == pytest.approx(1.5) and pair["high"] == pytest.approx(1.5)
    assert pair["wilcoxon_p"] == pytest.approx(2 / 2**12)


def test_a_ranking_by_one_outputs_metric_ranks_by_it():
    """The primary metric may name one output (``y2.iae``, not among the report's metrics): the
    ranking sorts by it (before, a KeyError after all the tuning)."""
    import pandas as pd

    rows = pd.DataFrame([
        {"controller": c, "set": "a", "seed": seed, "outcome": "completed", "y1.rmse": r, "y1.iae": 1.0, "y2.iae": i}
        for c, r, i in (("low-rmse", 0.1, 3.0), ("low-iae", 0.2, 1.0)) for seed in (1, 2)])
    table = ranking(rows, "y2.iae", seed=0)
    assert list(table["controller"]) == ["low-iae", "low-rmse"] and list(table["y2.iae"]) == [1.0, 3.0]
    assert list(ranking(rows, "rmse", seed=0)["controller"]) == ["low-rmse", "low-iae"]


def test_every_test_set_weighs_equally_in_the_ranking():
    """Three calm sets where A's error is half B's, one set (a stuck actuator) where both lose the
    pendulum and A's error is twice B's: the plain mean over the runs is decided by that set alone
    (B first), the score is the geometric mean of the ratios to each set's best: A (1 1 1 2)^(1/4),
    B (2 2 2 1)^(1/4), A first; the paired ratio of B to A is (2 2 2 1/2)^(1/4), the pooled ratio of
    means about 1/2."""
    import pandas as pd

    from fuzzyftc.study.stats import paired_comparison, relative_scores

    values = {"calm-1": (0.001, 0.002), "calm-2": (0.002, 0.004), "calm-3": (0.003, 0.006), "stuck": (10.0, 5.0)}
    rows = pd.DataFrame([
        {"controller": name, "set": label, "seed": seed, "outcome": "completed", "y1.rmse_after_fault": pair[c]}
        for label, pair in values.items() for seed in range(4) for c, name in enumerate("AB")])
    scores = relative_scores(rows, "rmse_after_fault", seed=0).set_index("controller")
    assert scores.loc["A", "score"] == pytest.approx(2 ** 0.25) and scores.loc["B", "score"] == pytest.approx(8 ** 0.25)
    assert scores.loc["A", "score_low"] == pytest.approx(2 ** 0.25)  # no spread within a set: a point
    table = ranking(rows, "rmse_after_fault", seed=0)
    assert list(table["controller"]) == ["A", "B"]
    assert table.set_index("controller").loc["A", "rmse_after_fault"] > table.set_index("controller").loc[
        "B", "rmse_after_fault"]  # the plain mean would have put B first
    pair = paired_comparison(rows, "rmse_after_fault", "A", "B", seed=0)
    assert pair["ratio"] == pytest.approx(4 ** 0.25) and pair["low"] == pytest.approx(4 ** 0.25)
    assert pair["pooled"] == pytest.approx(5.012 / 10.006)


def test_the_verdict_says_when_the_comparison_depends_on_the_tuning_seed():
    """B is worse than A with tuning seed 1 and better with seed 2: the sentence says so per seed
    (it used to call such a pair 'not distinguishable ... an interval contains 1')."""
    import pandas as pd

    from fuzzyftc.study.stats import verdict

    rows = pd.DataFrame([
        {"controller": name, "tuning_seed": ts, "choice": "constrained", "set": label, "family": "f", "group": "g",
         "seed": seed, "outcome": "completed", "y1.rmse_after_fault": base * factor}
        for ts, b_factor in ((1, 2.0), (2, 0.5)) for label, base in (("s1", 1.0), ("s2", 2.0))
        for seed in range(5) for name, factor in (("A", 1.0 + 0.01 * seed), ("B", b_factor * (1.0 + 0.01 * seed)))])
    text = " ".join(verdict(rows, "rmse_after_fault", 0, [], 1e6, transient=None))
    assert "B: rmse_after_fault 2 [2, 2], 0.5 [0.5, 0.5] times A's" in text
    assert "it depends on the tuning seed: worse with seed 1, better with seed 2" in text
    assert "an interval contains 1" not in text


def test_held_out_sets_are_labelled_interpolation_or_extrapolation(tmp_path):
    """Other magnitudes, onsets or a training fault alone: interpolation; another fault kind, a
    plant that differs, another mode or a noisy measurement: extrapolation, with the reason; the
    model-based controller keeps the nominal model where the plant differs."""
    text = SMALL_STUDY.replace('name = "smc"\nset = { "controller.kind" = "smc" }\n'
                               'parameters = [{ key = "controller.gain", low = 1.0, high = 50.0, log = true }]',
                               'name = "ct"\nset = { "controller.kind" = "computed-torque", "controller.K" = [4.0, 4.0] }\n'
                               'parameters = [{ key = "controller.K.0", low = 1.0, high = 50.0, log = true }]')
    text += """
[[study.test]]
name = "stuck"
set = { "faults" = [{ kind = "stuck", target = "u2", start = 6.0, end = 7.0 }] }
seeds = [3]
[[study.test]]
name = "effectiveness-alone"
set = { "faults" = [{ kind = "loss_of_effectiveness", target = "u1", start = 5.0, rho = 0.5 }] }
seeds = [3]
[[study.test]]
name = "heavier"
set = { "plant.params.m1" = 2.6 }
seeds = [3]
[[study.test]]
name = "sampled"
set = { "sim.mode" = "sampled" }
seeds = [3]
[[study.test]]
name = "noisy"
set = { "measurement_noise.variance" = 1e-4 }
seeds = [3]
"""
    plan = small_plan(tmp_path, text)
    labels = {run.set: (run.group, run.reasons) for run in plan.test_runs}
    assert labels["bias-5"] == ("interpolation", ()) and labels["bias-3-other-seeds"] == ("interpolation", ())
    assert labels["effectiveness-alone"] == ("interpolation", ())  # a training fault alone, on one actuator
    assert labels["stuck"] == ("extrapolation", ("faults not in training: stuck on u2",))
    assert labels["heavier"] == ("extrapolation", ("plant parameters: m1 2.0 -> 2.6",))
    assert labels["sampled"][0] == "extrapolation" and "sim.mode sampled" in labels["sampled"][1][0]
    assert labels["noisy"] == ("extrapolation", ("measurement noise (training: none)",))
    from fuzzyftc.scenarios.loader import validate_scenario

    index = [run.set for run in plan.test_runs].index("heavier")
    ct = validate_scenario(plan.test_raws("ct", {"controller.K.0": 4.0})[index])
    assert ct.plant.params["m1"] == 2.6 and ct.controller.model_params == {"m1": 2.0}  # the nominal model
    ct_on_bias = validate_scenario(plan.test_raws("ct", {"controller.K.0": 4.0})[0])
    assert ct_on_bias.controller.model_params == {}


@pytest.mark.parametrize("edit, message", [
    (('name = "smc"', 'name = "../../x"'), "a controller's name names its files"),
    (('name = "smc"', 'name = "/tmp/x"'), "a controller's name names its files"),
    (('set = { "controller.kind" = "smc" }', 'set = { "controller.kind" = "smc", "seed" = 3 }'),
     "key 'seed' is not the controller's"),
    (('{ key = "controller.gain", low = 1.0', '{ key = "faults.0.value", low = 1.0'),
     "key 'faults.0.value' is not the controller's"),
    (('set = { "faults.0.value" = 5.0 }', 'set = { "faults.0.value" = 5.0, "controller.kp" = 3.0 }'),
     "key 'controller.kp' belongs to the controllers"),
])
def test_controller_entries_cannot_change_the_world_or_leave_the_folder(tmp_path, edit, message):
    path = tmp_path / "bad.toml"
    path.write_text(SMALL_STUDY.replace(*edit, 1))
    done = runner.invoke(app, ["study", str(path), "--out", str(tmp_path / "out")])
    assert done.exit_code == EXIT_BAD_INPUT, done.output
    assert message in " ".join(done.output.split()), done.output
    assert not (tmp_path / "x").exists()


def test_the_test_set_shares_no_scenario_with_the_training_set(tmp_path):
    spec = read_study_file(STUDIES / "default.toml")
    plan = plan_study(spec, STUDIES, "default")
    train = {scenario_identity(raw, "train") for problem in plan.problems.values() for raw in problem.runs}
    test = {scenario_identity(run.raw, "test") for run in plan.test_runs}
    assert len(train) == 4 and len(test) == len(plan.test_runs) == 144  # the controllers share the world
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
    """The shipped default study with --quick: equal runs per controller, a ranking per tuning seed
    and choice on the post-fault window, a verdict, the machine recorded, six figures."""
    out = tmp_path / "study"
    done = cli("study", str(STUDIES / "default.toml"), "--out", str(out), "--quick", "--workers", "2")
    assert done.returncode == 0, done.stderr
    summary = json.loads((out / "summary.json").read_text())
    runs = summary["simulated_runs"]
    assert len({(v["tuning"], v["test"]) for v in runs.values()}) == 1  # the same for every controller
    assert runs["pid"]["tuning"] == 2 * 32 and runs["pid"]["test"] == 2 * 2 * 4  # seeds x choices x runs
    assert summary["primary"] == "rmse_after_fault" and summary["window"] == "after_fault"
    assert [(r["tuning_seed"], r["choice"]) for r in summary["rankings"]] == [
        (1, "constrained"), (2, "constrained"), (1, "unconstrained"), (2, "unconstrained")]
    assert [r["rank"] for r in summary["ranking"]] == [1, 2, 3, 4, 5]
    assert summary["verdict"][0].startswith(("With the limits of tuning", "No controller leads"))
    assert {d["controller"] for d in summary["deployability"]} == set(runs)
    assert summary["machine"]["llvm_cpu"] and "numba" in summary["machine"]["versions"]
    assert "optuna" in summary["machine"]["versions"] and summary["peak_memory_mb"]["main"] > 0
    html = (out / "report.html").read_text()
    assert html.count("data:image/png;base64,") == 6 and "Verdict" in html
    leader = summary["ranking"][0]["controller"]
    assert cli("run", str(out / "best" / f"{leader}.toml"), "--out", str(tmp_path / "run")).returncode == 0
    assert (out / "best" / f"{leader}-seed-2.toml").is_file()
    # a rerun without --resume keeps the study whole: refused before anything starts (issue 21)
    before = {p.name: p.read_bytes() for p in out.iterdir() if p.is_file()}
    again = cli("study", str(STUDIES / "default.toml"), "--out", str(out), "--quick", "--workers", "2")
    assert again.returncode == EXIT_BAD_INPUT and "Traceback" not in again.stderr, again.stderr
    assert "holds a study's tuning (study.db): continue it with --resume" in " ".join(again.stderr.split())
    assert {p.name: p.read_bytes() for p in out.iterdir() if p.is_file()} == before


def test_claims_study_quick(tmp_path):
    out = tmp_path / "claims"
    done = cli("study", str(STUDIES / "claims.toml"), "--out", str(out), "--quick", "--workers", "2")
    assert done.returncode == 0, done.stderr
    summary = json.loads((out / "summary.json").read_text())
    assert summary["trials"] == 16 and len(summary["checks"]) == 16
    assert summary["best_met"] == summary["most_met_by_a_trial"]
    assert set(summary["met_by_any"]) | set(summary["met_by_none"]) == {f"check{j:02d}" for j in range(1, 17)}
    assert set(summary["inverse_dynamics_peak"]) == {"paper-case1", "paper-case2", "paper-case3"}

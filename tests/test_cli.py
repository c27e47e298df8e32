"""The command line through Typer's test runner: outputs, and every class of bad input."""

import json

import numpy as np
import pandas as pd
import pytest
from typer.testing import CliRunner

from fuzzyftc.cli import EXIT_BAD_INPUT, EXIT_DIVERGED, app

runner = CliRunner()


def invoke(*args):
    return runner.invoke(app, list(args))


def test_run_writes_every_output(tmp_path):
    out = tmp_path / "run"
    res = invoke("run", "paper-case3", "--out", str(out), "--set", "sim.T=2", "--set", "controller.robust_term=tanh")
    assert res.exit_code == 0, res.output
    csv = pd.read_csv(out / "trajectory.csv")
    for col in ("t", "x11", "x12", "x21", "x22", "yd1", "yd2", "u1", "u2", "ua1", "ua2"):
        assert col in csv.columns
    assert len(csv) == 201
    parquet = pd.read_parquet(out / "trajectory.parquet")
    assert np.allclose(parquet["x11"], csv["x11"], rtol=1e-9)
    metrics = json.loads((out / "metrics.json").read_text())
    assert metrics["bounded"] is True and metrics["T"] == 2.0
    assert set(metrics["outputs"]) == {"y1", "y2"}
    assert (out / "figure.png").read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    # the resolved scenario reruns to the identical trajectory
    res2 = invoke("run", str(out / "scenario.toml"), "--out", str(tmp_path / "again"))
    assert res2.exit_code == 0, res2.output
    again = pd.read_parquet(tmp_path / "again" / "trajectory.parquet")
    assert again.equals(parquet)


def test_presets_and_show():
    res = invoke("presets")
    assert res.exit_code == 0
    for name in ("paper-case1", "paper-case2", "paper-case3"):
        assert name in res.output
    res = invoke("show", "paper-case2", "--set", "controller.gamma=3")
    assert res.exit_code == 0
    assert "gamma = 3.0" in res.output and 'ubar = "sin(t) + 0.7*cos(t)"' in res.output


@pytest.mark.parametrize("kind", ["daffttc", "adaptive-fuzzy", "pid", "smc", "computed-torque"])
def test_run_every_controller_kind(tmp_path, kind):
    out = tmp_path / kind
    res = invoke("run", "paper-case3", "--out", str(out), "--set", f"controller.kind={kind}", "--set", "sim.T=1",
                 "--set", "actuator.limit=50")
    assert res.exit_code == 0, res.output
    assert {p.name for p in out.iterdir()} >= {"trajectory.csv", "trajectory.parquet", "metrics.json",
                                                "figure.png", "scenario.toml"}
    metrics = json.loads((out / "metrics.json").read_text())
    assert set(metrics["inputs"]["u1"]) >= {"u_peak", "saturated_time", "energy", "chattering"}
    # the resolved scenario names the kind and reruns identically
    assert f'kind = "{kind}"' in (out / "scenario.toml").read_text()
    again = tmp_path / "again"
    assert invoke("run", str(out / "scenario.toml"), "--out", str(again)).exit_code == 0
    assert pd.read_parquet(again / "trajectory.parquet").equals(pd.read_parquet(out / "trajectory.parquet"))


def test_controllers_command_lists_kinds_parameters_and_defaults():
    res = invoke("controllers")
    assert res.exit_code == 0, res.output
    for text in ("daffttc", "adaptive-fuzzy", "pid", "smc", "computed-torque", "gamma", "2.0", "kp", "100.0",
                 "derivative_filter", "model_params", "leakage", "theta_radius", "back-calculation"):
        assert text in res.output, text


def test_kind_change_starts_a_fresh_section_in_either_order():
    a = invoke("show", "paper-case3", "--set", "controller.kind=pid", "--set", "controller.kp=7")
    b = invoke("show", "paper-case3", "--set", "controller.kp=7", "--set", "controller.kind=pid")
    assert a.exit_code == b.exit_code == 0, (a.output, b.output)
    assert a.output == b.output and "kp = 7" in a.output and "gamma" not in a.output.split("[controller]")[1].split("[")[0]


BAD_INPUTS = [
    (["--set", "controller.gamm=2"], ["controller.gamm", "allowed here", "gamma"]),
    (["--set", "sim.T=\"long\""], ["sim.T", "expected a number"]),
    (["--set", "controller.gamma=nan"], ["controller.gamma", "finite"]),
    (["--set", "controller.eta=inf"], ["controller.eta", "finite"]),
    (["--set", "controller.gamma=-1"], ["controller.gamma", "> 0"]),
    (["--set", "controller.delta0=0"], ["controller.delta0", "> 0"]),
    (["--set", "sim.dt=0"], ["sim.dt", "> 0"]),
    (["--set", "sim.T=-5"], ["sim.T", "> 0"]),
    (["--set", "sim.T=1.005"], ["sim.T", "multiple", "sim.dt"]),
    (["--set", "controller.K=[-1.0, 2.0]"], ["controller.K", "Hurwitz", "poles"]),
    (["--set", "controller.Q=[[1.0, 2.0], [0.0, 1.0]]"], ["controller.Q", "symmetric"]),
    (["--set", "controller.Q=[[1.0, 0.0], [0.0, -1.0]]"], ["controller.Q", "positive definite"]),
    (["--set", "filter.order=6"], ["filter.order", "1, 2, 3, 4, 5"]),
    (["--set", "fuzzy.widths=0"], ["fuzzy.widths", "> 0"]),
    (["--set", "faults.0.end=4.0"], ["faults[0]", "end", "start"]),
    (["--set", "faults.0.target=u7"], ["faults[0].target", "u7", "u1, u2"]),
    (["--set", "faults.2.ubar=__import__('os').system('echo pwned')"], ["faults[2].ubar", "refused", "__import__"]),
    (["--set", "controller.robust_term=smooth"], ["controller.robust_term", "sign", "sat", "tanh"]),
    (["--set", "sim.mode=fast"], ["sim.mode", "continuous", "sampled"]),
    (["--set", "plant.params.spring_form=other"], ["spring_form", "spooner-passino"]),
    (["--set", "plant.params.mass=3"], ["plant.params.mass", "m1"]),
    (["--set", "faults.9.start=1"], ["faults.9", "out of range"]),
    (["--set", "novalue"], ["KEY=VALUE"]),
    (["--set", "controller.kind=lqr"], ["controller.kind", "daffttc", "pid", "smc", "computed-torque"]),
    (["--set", "controller.kind=pid", "--set", "controller.gamma=2"],
     ["controller.gamma", "controller kind 'pid'", "kp", "ki", "kd"]),
    (["--set", "controller.kind=pid", "--set", "controller.kp=-1"], ["kp", ">= 0"]),
    (["--set", "controller.kind=pid", "--set", "controller.kd=[1, 2, 3]"], ["controller.kd", "one per subsystem"]),
    (["--set", "controller.kind=computed-torque", "--set", "controller.model_params.mass=2"],
     ["controller.model_params.mass", "m1"]),
    (["--set", "controller.kind=smc", "--set", "controller.switching=relay"], ["controller.switching", "sat"]),
    (["--set", "controller.leakage=sigma"], ["leakage_gain > 0"]),
    (["--set", "controller.leakage=theta"], ["controller.leakage", "none", "sigma", "e"]),
    (["--set", "actuator.limit=0"], ["actuator.limit", "> 0"]),
    (["--set", "actuator.limit=[1.0, 2.0, 3.0]"], ["actuator.limit", "one per input"]),
    (["--set", "actuator.torque=5"], ["actuator.torque", "limit"]),
]


@pytest.mark.parametrize("args,expected", BAD_INPUTS, ids=[a[0][1] for a in BAD_INPUTS])
def test_bad_input_one_line_message_nonzero_exit(tmp_path, args, expected):
    res = invoke("run", "paper-case2", "--out", str(tmp_path / "x"), *args)
    assert res.exit_code == EXIT_BAD_INPUT, res.output
    message = res.output.strip()
    assert "Traceback" not in message
    assert message.startswith("error:")
    for fragment in expected:
        assert fragment in message, (fragment, message)
    assert not (tmp_path / "x").exists()


def test_unknown_preset_missing_file_and_toml_syntax(tmp_path):
    res = invoke("run", "paper-case9")
    assert res.exit_code == EXIT_BAD_INPUT and "no such preset or file" in res.output and "paper-case1" in res.output
    res = invoke("run", str(tmp_path / "nothing.toml"))
    assert res.exit_code == EXIT_BAD_INPUT and "nothing.toml" in res.output
    bad = tmp_path / "bad.toml"
    bad.write_text("[sim\nT = 3\n")
    res = invoke("run", str(bad))
    assert res.exit_code == EXIT_BAD_INPUT and "TOML syntax error" in res.output and "bad.toml" in res.output
    unknown = tmp_path / "unknown.toml"
    unknown.write_text("[simulation]\nT = 3\n")
    res = invoke("run", str(unknown))
    assert res.exit_code == EXIT_BAD_INPUT and "unknown key 'simulation'" in res.output


def test_user_fault_table_in_file(tmp_path):
    path = tmp_path / "mine.toml"
    path.write_text(
        'name = "mine"\n[sim]\nT = 2.0\n[disturbance]\nkind = "none"\n'
        '[[faults]]\ntarget = "u2"\nstart = 1.0\nend = 1.5\nrho = "0.5 + 0.1*sin(t)"\nubar = "0.2*x21"\n')
    res = invoke("run", str(path), "--out", str(tmp_path / "o"))
    assert res.exit_code == 0, res.output
    csv = pd.read_csv(tmp_path / "o" / "trajectory.csv")
    active = (csv.t >= 1.0) & (csv.t < 1.5)
    expected = (0.5 + 0.1 * np.sin(csv.t)) * csv.u2 + 0.2 * csv.x21
    assert np.allclose(csv.ua2[active], expected[active], rtol=1e-8, atol=1e-8)
    assert np.allclose(csv.ua2[~active], csv.u2[~active], rtol=1e-8, atol=1e-8)
    assert np.allclose(csv.ua1, csv.u1, rtol=1e-8, atol=1e-8)


def test_diverging_run_writes_what_it_has_and_exits_nonzero(tmp_path):
    out = tmp_path / "div"
    res = invoke("run", "paper-case3", "--out", str(out), "--set", "sim.divergence_bound=0.8")
    assert res.exit_code == EXIT_DIVERGED, res.output
    assert "diverged at t =" in res.output
    metrics = json.loads((out / "metrics.json").read_text())
    assert metrics["bounded"] is False and metrics["diverged_at"] > 0
    csv = pd.read_csv(out / "trajectory.csv")
    assert len(csv) == metrics["samples"] < 2001
    assert np.isfinite(csv.drop(columns=[]).to_numpy()).all()
    assert abs(csv.t.iloc[-1] + 0.01 - metrics["diverged_at"]) < 1e-9


def test_lock_in_place_is_the_bias_of_table1(tmp_path):
    outs = []
    for kind in ("bias", "lock_in_place"):
        path = tmp_path / f"{kind}.toml"
        path.write_text(f'[sim]\nT = 1.0\n[disturbance]\nkind = "none"\n'
                        f'[[faults]]\nkind = "{kind}"\ntarget = "u1"\nstart = 0.5\nvalue = 2.0\n')
        res = invoke("run", str(path), "--out", str(tmp_path / kind))
        assert res.exit_code == 0, res.output
        outs.append(pd.read_csv(tmp_path / kind / "trajectory.csv"))
    assert outs[0].drop(columns=[]).equals(outs[1])
    after = outs[0].t >= 0.5
    assert np.allclose(outs[0].ua1[after], outs[0].u1[after] + 2.0, rtol=0, atol=1e-9)

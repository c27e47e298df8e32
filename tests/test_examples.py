"""The examples are runnable scripts; these tests keep them working and check what they print."""

import json
import runpy
import subprocess
import sys
from pathlib import Path

import pandas as pd

EXAMPLES = Path(__file__).parent.parent / "examples"


def test_quickstart(tmp_path, monkeypatch, capsys):
    monkeypatch.chdir(tmp_path)
    runpy.run_path(str(EXAMPLES / "quickstart.py"), run_name="__main__")
    out = capsys.readouterr().out.splitlines()
    assert out[0].startswith("sign rmse y1 = ") and out[1].startswith("tanh rmse y1 = ")
    chattering = [float(line.split("chattering u1 = ")[1].split()[0]) for line in out]
    assert chattering[1] < chattering[0] / 5  # the smooth law chatters far less (docs/reproduction.md)
    assert (tmp_path / "case3.png").stat().st_size > 10_000


def test_custom_plant(tmp_path, monkeypatch, capsys):
    monkeypatch.chdir(tmp_path)
    runpy.run_path(str(EXAMPLES / "custom_plant.py"), run_name="__main__")
    out = capsys.readouterr().out
    assert out.startswith("bounded: True")
    assert (tmp_path / "two_link_arm.png").stat().st_size > 10_000


def test_sensor_fault_scenario_through_the_cli(tmp_path):
    from typer.testing import CliRunner

    from fuzzyftc.cli import app

    res = CliRunner().invoke(app, ["run", str(EXAMPLES / "sensor_faults.toml"), "--out", str(tmp_path)])
    assert res.exit_code == 0, res.output
    frame = pd.read_csv(tmp_path / "trajectory.csv")
    after = frame.t >= 8.0
    assert abs((frame.x12_measured - frame.x12)[after] - 0.2).max() < 1e-9
    assert abs((frame.x12_measured - frame.x12)[~after]).max() == 0.0
    gain = (frame.t >= 8.0) & (frame.t < 14.0)
    assert abs(frame.x22_measured[gain] - 0.8 * frame.x22[gain]).max() < 1e-9


def test_choose_gains_writes_the_study(tmp_path):
    res = subprocess.run([sys.executable, str(EXAMPLES / "choose_gains.py"), str(tmp_path)],
                         capture_output=True, text=True, timeout=600)
    assert res.returncode == 0, res.stderr
    assert "chosen: p = 0.75, K = [0.5625, 1.5], Q = 10 I" in res.stdout
    sweep = json.loads((tmp_path / "kq_sweep.json").read_text())
    assert sweep["best"] == {"pole": 0.75, "q": 10.0, "K": [0.5625, 1.5], "Q": 10.0}
    assert (tmp_path / "kq_sensitivity.png").stat().st_size > 10_000


def test_custom_controller(tmp_path, monkeypatch, capsys):
    monkeypatch.chdir(tmp_path)
    namespace = runpy.run_path(str(EXAMPLES / "custom_controller.py"), run_name="__main__")
    out = capsys.readouterr().out
    assert out.startswith("bounded: True, rmse y1 = ")
    assert (tmp_path / "adaptive_smc.png").stat().st_size > 10_000
    # its law, read back from the logs: u = k sat(s / phi), k' = rate |s| >= 0
    import numpy as np

    import fuzzyftc

    r = fuzzyftc.simulate(fuzzyftc.load_scenario("paper-case1", {"controller.kind": "adaptive-smc", "sim.T": 3.0}))
    config = namespace["AdaptiveSmcConfig"]()
    np.testing.assert_allclose(r.u, r.gain * np.clip(r.s / config.boundary_width, -1, 1), rtol=1e-12, atol=1e-12)
    assert np.all(np.diff(r.gain, axis=0) >= 0) and r.gain[-1, 0] > config.gain0
    assert r.metrics()["inputs"]["u1"]["gain_final"] == r.gain[-1, 0]


def test_custom_controller_through_the_cli(tmp_path):
    from typer.testing import CliRunner

    from fuzzyftc.cli import app

    res = CliRunner().invoke(app, ["run", "paper-case1", "--module", str(EXAMPLES / "custom_controller.py"),
                                   "--set", "controller.kind=adaptive-smc", "--set", "sim.T=2", "--out", str(tmp_path)])
    assert res.exit_code == 0, res.output
    frame = pd.read_csv(tmp_path / "trajectory.csv")
    assert {"s1", "gain1", "s2", "gain2"} <= set(frame.columns)
    metrics = json.loads((tmp_path / "metrics.json").read_text())
    assert metrics["inputs"]["u2"]["gain_final"] > 5.0

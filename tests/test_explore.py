"""`fuzzyftc explore`: controls from the schema, the drawn data, and the app in headless Chromium.

The browser tests start `fuzzyftc explore paper-case3 --port 0 --no-browser` (the README's
command) and drive it with Playwright; the functions that drive the page are shared with
benchmarks/explore_latency.py.
"""

import asyncio
import concurrent.futures
import gc
import json
import math
import re
import statistics
import sys
import threading
import time
import tomllib
import urllib.error
import urllib.request
import weakref
from pathlib import Path

import numpy as np
import pandas as pd
import param
import pytest
from playwright.sync_api import sync_playwright
from typer.testing import CliRunner

import fuzzyftc
from fuzzyftc.cli import app
from fuzzyftc.controllers import SWITCHING, controller_kinds, get_controller
from fuzzyftc.explore import app as explore_app
from fuzzyftc.explore.app import MAX_COST, Explorer, message_key
from fuzzyftc.explore.server import make_server
from fuzzyftc.explore.controls import NumberSlider, field_kind, read_text, slider_bounds, toml_text
from fuzzyftc.explore.figures import MAX_POINTS, EightPanels, data_extent, envelope, run_columns
from fuzzyftc.metrics import to_json_ready
from fuzzyftc.scenarios import model
from fuzzyftc.scenarios.loader import parse_overrides, read_scenario
from fuzzyftc.simulation.engine import estimated_cost

sys.path.insert(0, str(Path(__file__).parent.parent / "benchmarks"))
import explore_latency as driver  # noqa: E402

SECTIONS = [model.PlantConfig, model.ReferenceConfig, model.FuzzyConfig, model.FilterConfig, model.ActuatorConfig,
            model.DisturbanceConfig, model.MeasurementNoiseConfig, model.ActuatorFaultConfig,
            model.SensorFaultConfig, model.SimConfig, model.MetricsConfig]


# -- controls from the schema (no browser) --------------------------------------------------------
def test_every_field_shows_a_value_that_reads_back_as_the_cli_reads_it():
    """For every field of every section and controller: the text a control shows for the field's
    default reads back to the default, exactly as `--set KEY=VALUE` reads that text."""
    configs = SECTIONS + [get_controller(kind).Config for kind in controller_kinds()]
    checked = 0
    for config in configs:
        for name, info in config.model_fields.items():
            default = info.get_default(call_default_factory=True)
            if default is None or default.__class__.__name__ == "PydanticUndefinedType":
                continue
            kind = field_kind(info, default)
            if kind in ("toml", "expression"):
                text = toml_text(default)
                assert read_text(kind, text) == default, (config.__name__, name, text)
                assert parse_overrides([f"k={text}"])["k"] == default, (config.__name__, name)
                checked += 1
    assert checked >= 15
    assert toml_text({"spring_form": "paper", "g": 9.81}) == '{spring_form = "paper", g = 9.81}'
    assert read_text("toml", "") is None and read_text("text", "") == ""


def test_widgets_follow_the_annotations():
    _, raw = read_scenario("paper-case3")
    explorer = Explorer(raw, compare=None)
    controls = {key: control for (target, key), control in explorer.controls.items() if target == "A"}
    robust = controls["controller.robust_term"].widget
    assert list(robust.options) == list(SWITCHING) and robust.value == "sign"  # a Literal: its choices
    assert list(controls["controller.kind"].widget.options) == controller_kinds()  # the registry
    assert isinstance(controls["controller.gamma"].widget, NumberSlider)
    assert controls["controller.gamma"].widget.start > 0  # Positive
    assert controls["controller.leakage_gain"].widget.start == 0  # NonNegative
    assert controls["faults.0.value"].widget.start < 0 < controls["faults.0.value"].widget.end  # Real
    assert controls["faults.0.value"].widget.value == 3.0  # Table 6's bias
    assert controls["faults.2.ubar"].kind == "expression"
    assert controls["faults.2.ubar"].widget.value == "(4 + x11)*cos(2*t) - (2 + x12)*sin(2*t)"
    assert controls["controller.K"].widget.value == "[0.5625, 1.5]"  # a list: its TOML
    assert controls["filter.order"].kind == "integer"
    # a bias fault shows the bias's fields only (ACTUATOR_FAULT_FIELDS), a drift the drift's
    assert {k for k in controls if k.startswith("faults.0.")} == {f"faults.0.{n}" for n in
                                                                 ("kind", "target", "start", "end", "value")}
    assert {k for k in controls if k.startswith("faults.1.")} >= {"faults.1.rate", "faults.1.origin"}
    # the resolved default of a key the file leaves out: the fault time is the earliest onset
    assert controls["metrics.fault_time"].widget.value == 5.0
    start, end, step = slider_bounds(0.01, model.SimConfig.model_fields["dt"].metadata)
    assert start == step > 0 and end == pytest.approx(0.02) and step == pytest.approx(1e-4)


def _release(slider, value):
    """What the browser sends when a slider is released at ``value``."""
    with param.parameterized.edit_constant(slider):
        slider.value_throttled = value


def test_edits_are_validated_by_the_schema_and_kinds_bring_their_fields():
    _, raw = read_scenario("paper-case3")
    explorer = Explorer(raw, compare=None)
    control = explorer.controls[("A", "faults.2.ubar")]
    control.widget.value_input = "(4 + x11)*cos(2*t) - __import__('os')"  # typed, not committed
    assert "faults[2].ubar" in control.message.object and "not allowed" in control.message.object
    assert explorer.raw["faults"][2]["ubar"] == raw["faults"][2]["ubar"]  # typing alone changes nothing
    control.widget.value_input = "(4 + x11)*cos(2*t)"
    assert control.message.object == ""
    _release(explorer.controls[("A", "sim.dt")].widget, 0.03)  # 20 s is not a multiple of 0.03 s
    assert explorer.valid["A"] is None
    assert "sim.T = 20.0 is not a multiple of sim.dt = 0.03" in explorer.slots[("A", "sim")].message.object
    _release(explorer.controls[("A", "sim.dt")].widget, 0.02)
    assert explorer.valid["A"] is not None and explorer.valid["A"].sim.dt == 0.02
    # controller.kind: a fresh section of that kind, with that kind's controls
    explorer.controls[("A", "controller.kind")].widget.value = "pid"
    keys = {k for (t, k) in explorer.controls if t == "A" and k.startswith("controller.")}
    assert keys == {f"controller.{name}" for name in get_controller("pid").Config.model_fields}
    assert explorer.valid["A"].controller.kind == "pid" and explorer.raw["controller"] == {"kind": "pid"}
    # a fault's kind: the fields of that kind, and the schema's message for the one it needs
    explorer.controls[("A", "faults.0.kind")].widget.value = "drift"
    assert explorer.raw["faults"][0] == {"kind": "drift", "target": "all", "start": 5.0}
    assert "a 'drift' fault needs 'rate'" in explorer.slots[("A", "faults.0")].message.object
    explorer.controls[("A", "faults.0.rate")].widget.value = "0.25"
    assert explorer.valid["A"].faults[0].rate == 0.25 and explorer.slots[("A", "faults.0")].message.object == ""
    assert message_key("faults[0].rho = 'x': ...") == "faults.0.rho"


#: 30 Gaussian sets on each of the four states: 810,000 rules per subsystem (the issue's frozen tab)
THIRTY_SETS = [round(float(c), 3) for c in np.linspace(-3.5, 3.5, 30)]


def test_a_run_beyond_the_cost_bound_is_refused_naming_the_key():
    """One run of 20,000 steps of 810,000 rules (53 s of the server's loop before) is refused
    before it starts, the message beside sim.T; 2,000 steps of them are allowed (and run on
    the long runs' threads)."""
    _, raw = read_scenario("paper-case3")
    costly = {**raw, "fuzzy": {**raw["fuzzy"], "centers": THIRTY_SETS}, "sim": {**raw["sim"], "T": 200.0}}
    assert estimated_cost(validate(costly)) > MAX_COST
    explorer = Explorer(costly, compare=None)
    assert explorer.valid["A"] is None and explorer.results["A"] is None  # nothing ran
    message = explorer.controls[("A", "sim.T")].message.object
    assert "sim.T = 200: 20,000 steps, 1,620,000 fuzzy rules (fuzzy.centers)" in message, message
    assert "the explorer runs at most 4e+10" in message and "use fewer fuzzy sets" in message
    assert "sim.T = 200" in explorer.general.message.object  # also listed above the plots
    shorter = {**costly, "sim": {**raw["sim"], "T": 20.0}}
    assert explore_app.QUICK_COST < estimated_cost(validate(shorter)) <= MAX_COST
    assert Explorer(shorter, compare=None).valid["A"] is not None


def validate(raw):
    from fuzzyftc.scenarios.loader import validate_scenario

    return validate_scenario(raw)


def test_explore_refuses_bad_input_before_serving():
    runner = CliRunner()
    for args, words in ((["nonexistent"], "no such preset or file"),
                        (["paper-case3", "--set", "sim.T=-1"], "sim.T = -1"),
                        (["paper-case3", "--compare", "foo"], "unknown controller kind")):
        res = runner.invoke(app, ["explore", *args, "--no-browser"])
        assert res.exit_code == 2 and words in res.output, (args, res.output)


def test_envelope_keeps_every_extreme_and_short_runs_whole():
    t = np.arange(20001) * 0.01
    rng = np.random.default_rng(3)
    y = np.sin(t) + 0.1 * rng.standard_normal(t.size)
    y[12345] = 7.0  # one spike
    t_out, columns = envelope(t, {"y": y}, max_points=1000)
    assert t_out.size <= 1000 and columns["y"].size == t_out.size
    assert columns["y"].max() == 7.0 and columns["y"].min() == y.min()  # every sample's extremes
    assert np.all(np.diff(t_out) >= 0) and t_out[0] == t[0] and t_out[-1] == t[-1]
    # buckets of 41 samples (20001 / 500, rounded up), the last one of the 34 left over
    width, rest = 41, 34
    assert t.size % width == rest
    assert t_out.size == 2 * math.ceil(t.size / width)
    assert np.array_equal(t_out[:4], [t[0], t[width - 1], t[width], t[2 * width - 1]])
    spike = 12345 // width
    assert 7.0 in columns["y"][2 * spike : 2 * spike + 2]
    assert sorted(columns["y"][-2:]) == [y[-rest:].min(), y[-rest:].max()]
    short_t, short = envelope(t[:500], {"y": y[:500]}, max_points=1000)
    assert short_t is not None and np.array_equal(short["y"], y[:500])


# -- the app in headless Chromium ------------------------------------------------------------------
@pytest.fixture(scope="module")
def explorer_url():
    process, url = driver.start_explorer("paper-case3")
    yield url
    process.terminate()
    process.wait(timeout=30)


@pytest.fixture(scope="module")
def browser():
    with sync_playwright() as playwright:
        chromium = playwright.chromium.launch(executable_path=driver.CHROMIUM, args=driver.CHROMIUM_ARGS)
        yield chromium
        chromium.close()


def _metrics_table(page) -> dict[str, list[str]]:
    rows = page.locator(".explore-metrics table tbody tr")
    rows.first.wait_for()
    return {cells[0]: cells[1:] for cells in rows.evaluate_all(
        "rows => rows.map(r => Array.from(r.children).map(c => c.innerText.trim()))")}


def _flat_metrics(result) -> dict[str, object]:
    frame = fuzzyftc.metrics_frame([result]).drop(columns="scenario")
    return frame.iloc[0].to_dict()


def _assert_table_matches(table, column, result):
    for key, value in _flat_metrics(result).items():
        shown = table[key][column]
        if isinstance(value, bool) or value is None:
            assert shown == {True: "yes", False: "no", None: "—"}[value], key
        elif isinstance(value, str):  # outcome
            assert shown == value, key
        elif math.isinf(value):
            assert shown == "inf", key
        else:
            assert float(shown) == pytest.approx(value, rel=1e-5, abs=1e-12), key


def _wait_for_new_data(page, before):
    page.wait_for_function(
        "(before) => { const d = Bokeh.documents[Bokeh.documents.length - 1];"
        " const y = d.get_model_by_name('trace-A').data.y1; return y.length && y[y.length - 1] !== before; }",
        arg=before, timeout=60_000)
    page.wait_for_timeout(300)  # the metrics table and run B come in the same message; let it render


def _set_number(page, key, value):
    """Type ``value`` into the editable box of the slider of ``key`` and commit it."""
    box = page.locator(f".explore-a-{key.replace('.', '-')} input").first
    box.fill(str(value))
    box.press("Enter")


def test_slider_redraws_the_plots_and_metrics_as_simulate_gives_them(browser, explorer_url):
    page = driver.open_explorer(browser, explorer_url)
    base = fuzzyftc.simulate(fuzzyftc.load_scenario("paper-case3"))
    # the browser gets each signal's min-max envelope (figures.envelope, two points per pixel
    # column): the extremes of every sample, at the first and last time of each bucket
    plotted = driver.source_column(page, "trace-A", "y1")
    assert np.array_equal(plotted, run_columns(base)["y1"])
    assert len(plotted) <= MAX_POINTS < base.t.size
    assert max(plotted) == base.x[:, 0].max() and min(plotted) == base.x[:, 0].min()
    assert driver.source_column(page, "trace-A", "t")[-1] == base.t[-1]
    before = _metrics_table(page)
    _assert_table_matches(before, 0, base)

    y1_before = driver.source_column(page, "trace-A", "y1")[-1]
    driver.drag_slider(page, driver.SLIDER, 40)
    _wait_for_new_data(page, y1_before)
    bias = float(page.locator(f"{driver.SLIDER} input").first.input_value())
    assert bias != 3.0
    expected = fuzzyftc.simulate(fuzzyftc.load_scenario("paper-case3", {"faults.0.value": bias}))
    expected_b = fuzzyftc.simulate(fuzzyftc.load_scenario("paper-case3", {"faults.0.value": bias,
                                                                          "controller.kind": "pid"}))
    for column, values in run_columns(expected).items():
        assert np.array_equal(driver.source_column(page, "trace-A", column), values), column
    for column, values in run_columns(expected_b).items():
        assert np.array_equal(driver.source_column(page, "trace-B", column), values), column
    after = _metrics_table(page)
    assert after["y1.rmse"] != before["y1.rmse"]
    _assert_table_matches(after, 0, expected)
    _assert_table_matches(after, 1, expected_b)
    page.close()


def test_an_invalid_expression_shows_the_schemas_message(browser, explorer_url):
    page = driver.open_explorer(browser, explorer_url)
    y1 = driver.source_column(page, "trace-A", "y1")
    box = page.locator(".explore-a-faults-2-ubar input").first
    box.fill("(4 + x11)*cos(2*t) - __import__('os')")
    message = page.locator(".explore-message-faults-2-ubar")
    shown = message.get_by_text("is not allowed")  # as it is typed, before Enter
    shown.wait_for(timeout=10_000)
    assert "faults[2].ubar" in shown.inner_text() and "'__import__'" in shown.inner_text()
    box.press("Enter")
    page.locator(".explore-status").get_by_text("the scenario as edited is invalid").wait_for(timeout=10_000)
    assert driver.source_column(page, "trace-A", "y1") == y1  # the plots keep the last valid scenario
    box.fill("(4 + x11)*cos(2*t)")
    box.press("Enter")
    _wait_for_new_data(page, y1[-1])
    assert not message.is_visible()
    expected = fuzzyftc.simulate(fuzzyftc.load_scenario("paper-case3", {"faults.2.ubar": "(4 + x11)*cos(2*t)"}))
    assert np.array_equal(driver.source_column(page, "trace-A", "y1"), run_columns(expected)["y1"])
    page.close()


def test_exports_rerun_to_the_same_metrics(browser, explorer_url, tmp_path):
    page = driver.open_explorer(browser, explorer_url)
    before = driver.source_column(page, "trace-A", "y1")[-1]
    driver.open_section(page, "controller A")
    _set_number(page, "controller.gamma", 3.5)
    _wait_for_new_data(page, before)
    table = _metrics_table(page)
    files = {}
    for what in ("toml", "csv", "parquet", "png"):
        with page.expect_download() as download:
            page.locator(f".explore-export-{what} button").click()
        files[what] = tmp_path / download.value.suggested_filename
        download.value.save_as(files[what])
    assert files["toml"].name == "paper-case3-A.toml"
    assert tomllib.loads(files["toml"].read_text())["controller"]["gamma"] == 3.5
    out = tmp_path / "rerun"
    res = CliRunner().invoke(app, ["run", str(files["toml"]), "--out", str(out)])
    assert res.exit_code == 0, res.output
    rerun = json.loads((out / "metrics.json").read_text())
    expected = fuzzyftc.simulate(fuzzyftc.load_scenario("paper-case3", {"controller.gamma": 3.5}))
    assert rerun == json.loads(json.dumps(to_json_ready(expected.metrics())))  # the same run, bit for bit
    _assert_table_matches(table, 0, expected)
    frame = pd.read_csv(files["csv"])
    assert np.array_equal(frame["x11"].to_numpy(), expected.x[:, 0])  # CSV floats round-trip exactly
    pd.testing.assert_frame_equal(pd.read_parquet(files["parquet"]), expected.to_pandas())
    assert files["png"].read_bytes()[:8] == b"\x89PNG\r\n\x1a\n" and files["png"].stat().st_size > 20_000
    page.close()


_VISIBLE = ("(name) => [...Bokeh.documents[Bokeh.documents.length - 1].all_models]"
            ".filter(m => m.type === 'GlyphRenderer' && m.data_source.name === name).map(m => m.visible)")


def test_a_legend_entry_hides_its_lines_in_every_panel(browser, explorer_url):
    page = driver.open_explorer(browser, explorer_url)
    entries = page.locator(".bk-Legend .bk-item")
    assert entries.all_inner_texts() == ["desired", "A", "B", "A applied", "B applied"]
    assert page.evaluate(_VISIBLE, "trace-A") == [True] * 10  # y, v, e, u and the applied u of 2 subsystems
    entries.filter(has_text=re.compile("^A$")).click()  # the server hides the lines the entry stands for
    page.wait_for_function(f"() => ({_VISIBLE})('trace-A').filter(v => !v).length == 8", timeout=10_000)
    assert sorted(page.evaluate(_VISIBLE, "trace-A")) == [False] * 8 + [True] * 2  # the applied torques stay
    assert page.evaluate(_VISIBLE, "trace-B") == [True] * 10
    entries.filter(has_text=re.compile("^A$")).click()
    page.wait_for_function(f"() => ({_VISIBLE})('trace-A').every(v => v)", timeout=10_000)
    page.close()


def test_two_tabs_keep_their_own_scenarios(browser, explorer_url):
    first = driver.open_explorer(browser, explorer_url)
    second = driver.open_explorer(browser, explorer_url)
    y1_first, y1_second = (driver.source_column(p, "trace-A", "y1")[-1] for p in (first, second))
    _set_number(first, "faults.0.value", 1.0)
    _wait_for_new_data(first, y1_first)
    _set_number(second, "faults.0.value", 5.0)
    _wait_for_new_data(second, y1_second)
    first.wait_for_timeout(300)
    for page, bias in ((first, 1.0), (second, 5.0)):
        expected = fuzzyftc.simulate(fuzzyftc.load_scenario("paper-case3", {"faults.0.value": bias}))
        assert np.array_equal(driver.source_column(page, "trace-A", "y1"), run_columns(expected)["y1"]), bias
        assert page.locator(f"{driver.SLIDER} input").first.input_value() in (str(bias), f"{bias:g}")
    first.close()
    second.close()


def test_a_long_run_shows_progress_and_can_be_cancelled(browser, explorer_url):
    page = driver.open_explorer(browser, explorer_url)
    driver.open_section(page, "sim")
    _set_number(page, "sim.T", 20000)  # 2,000,000 steps
    progress = page.locator("progress.explore-progress")
    progress.wait_for(state="visible", timeout=20_000)
    page.locator(".explore-status").get_by_text("running").wait_for(timeout=10_000)
    # the bar is the mean over the runs (of 1000); above 510, run B has done more than 2 % (400 s),
    # whatever run A did (it diverges at 92 s): B has samples when it is cancelled
    for _ in range(200):
        if float(progress.get_attribute("value") or 0) > 510:
            break
        page.wait_for_timeout(100)
    page.locator(".explore-cancel button").click()
    page.locator(".explore-status").get_by_text("B (pid): cancelled at t =").wait_for(timeout=20_000)
    # the cancelled run's samples follow the status (on a loaded machine, a moment later)
    page.wait_for_function("() => { const d = Bokeh.documents[Bokeh.documents.length - 1];"
                           " return d.get_model_by_name('trace-B').data.t.length > 0; }", timeout=20_000)
    t = driver.source_column(page, "trace-B", "t")  # (run A, DAFFTTC on Table 6's drift, diverges at 92 s)
    assert 100 < t[-1] < 20000
    page.close()


def test_a_tabs_costly_run_does_not_hold_up_another_tab(browser, explorer_url):
    """Tab 1 starts a run of 810,000 rules x 6,000 steps (tens of seconds); tab 2 opens and gets
    the runs of an edit drawn while tab 1's run is still going (before, the run held the
    server's loop, and tab 2 waited for its end)."""
    first = driver.open_explorer(browser, explorer_url)
    driver.open_section(first, "sim")
    y1_first = driver.source_column(first, "trace-A", "y1")[-1]
    _set_number(first, "sim.T", 60)  # 6,000 steps of the paper's 625 rules: a quick run
    _wait_for_new_data(first, y1_first)
    driver.open_section(first, "fuzzy")
    box = first.locator(".explore-a-fuzzy-centers input").first
    box.fill(str(THIRTY_SETS))
    box.press("Enter")
    first.locator(".explore-status").get_by_text("running A").wait_for(timeout=30_000)
    second = driver.open_explorer(browser, explorer_url)
    y1_second = driver.source_column(second, "trace-A", "y1")[-1]
    _set_number(second, "faults.0.value", 1.0)
    _wait_for_new_data(second, y1_second)
    expected = fuzzyftc.simulate(fuzzyftc.load_scenario("paper-case3", {"faults.0.value": 1.0}))
    assert np.array_equal(driver.source_column(second, "trace-A", "y1"), run_columns(expected)["y1"])
    # the order: tab 2's runs were drawn while tab 1's run was still going
    assert first.locator(".explore-status").get_by_text("running A").is_visible()
    first.locator(".explore-cancel button").click()
    first.locator(".explore-status").get_by_text("cancelled at t =").wait_for(timeout=60_000)
    first.close()
    second.close()


def test_update_latency_is_measured_and_printed(browser, explorer_url):
    page = driver.open_explorer(browser, explorer_url)
    latencies = driver.measure_latency(page, repeats=6)
    print(f"\nexplore latency, slider release -> redrawn plots (paper-case3, runs A and B): "
          f"{', '.join(f'{v:.0f}' for v in latencies)} ms; median {statistics.median(latencies):.0f} ms")
    assert len(latencies) == 6 and all(v > 0 for v in latencies)
    page.close()


def test_ranges_are_fitted_on_the_server_as_bokehs_datarange1d_pads_them():
    # DataRange1d's defaults: a tenth of the span added, split between both ends; 2 around a constant
    assert data_extent([np.array([0.0, 10.0]), np.array([np.nan, np.inf, 4.0])]) == pytest.approx((-0.5, 10.5))
    assert data_extent([np.array([3.0, 3.0])]) == pytest.approx((3 - 1.0005, 3 + 1.0005))
    assert data_extent([np.array([np.nan]), np.array([])]) is None
    result = fuzzyftc.simulate(fuzzyftc.load_scenario("paper-case3"))
    other = fuzzyftc.simulate(fuzzyftc.load_scenario("paper-case3", {"controller.kind": "pid"}))
    panels = EightPanels(result.plant)
    panels.show_run("A", result)
    panels.show_reference(result)
    panels.fit_ranges()
    x_range, _ = panels.extents[0]
    assert (x_range.start, x_range.end) == pytest.approx((-1.0, 21.0))  # t from 0 to 20 s
    y_range, shown = panels.extents[1]  # panel (A): y1 against y_d1, with runs A and B
    assert {column for _, column in shown} == {"yd1", "y1"}
    low, high = min(result.x[:, 0].min(), result.yd[:, 0].min()), max(result.x[:, 0].max(), result.yd[:, 0].max())
    assert (y_range.start, y_range.end) == pytest.approx((low - 0.05 * (high - low), high + 0.05 * (high - low)))
    # a range the user zoomed keeps its view, with the reset tool going to the new data's extent
    y_range.start, y_range.end = -0.1, 0.1
    panels.show_run("B", other)
    panels.fit_ranges()
    low, high = min(low, other.x[:, 0].min()), max(high, other.x[:, 0].max())
    assert (y_range.start, y_range.end) == (-0.1, 0.1)
    assert (y_range.reset_start, y_range.reset_end) == pytest.approx((low - 0.05 * (high - low), high + 0.05 * (high - low)))
    y_range.start, y_range.end = y_range.reset_start, y_range.reset_end  # what the reset tool does
    panels.show_run("B", None)
    panels.fit_ranges()  # fitted again
    assert y_range.end == pytest.approx(max(result.x[:, 0].max(), result.yd[:, 0].max()) + 0.05 * (
        max(result.x[:, 0].max(), result.yd[:, 0].max()) - min(result.x[:, 0].min(), result.yd[:, 0].min())))


# -- the server's sessions and hosts (a server in this process, whose sessions can be looked at) ----
@pytest.fixture()
def served(monkeypatch):
    """``(server, explorers)``: an explorer server on a free port, run on a thread of this process,
    that discards a session 0.2 s after its last connection; ``explorers`` holds a weak reference
    to every Explorer its sessions made."""
    explorers: list[weakref.ref] = []
    plain_init = Explorer.__init__

    def recording_init(self, *args, **kwargs):
        plain_init(self, *args, **kwargs)
        explorers.append(weakref.ref(self))

    monkeypatch.setattr(Explorer, "__init__", recording_init)
    _, raw = read_scenario("paper-case3")
    started: concurrent.futures.Future = concurrent.futures.Future()

    def serve():
        asyncio.set_event_loop(asyncio.new_event_loop())
        server = make_server(raw, port=0, check_unused_sessions_milliseconds=200,
                             unused_session_lifetime_milliseconds=200)
        server.start()
        started.set_result(server)
        server.io_loop.start()

    thread = threading.Thread(target=serve, daemon=True)
    thread.start()
    server = started.result(timeout=60)
    yield server, explorers
    server.io_loop.add_callback(lambda: (server.stop(), server.io_loop.stop()))
    thread.join(timeout=30)


def _on_loop(server, function):
    """``function()`` called on the server's own loop (its sessions change there)."""
    done: concurrent.futures.Future = concurrent.futures.Future()
    server.io_loop.add_callback(lambda: done.set_result(function()))
    return done.result(timeout=30)


def _get(url, host=None):
    """``(status, body)`` of a GET of ``url``, with another ``Host`` header if given."""
    request = urllib.request.Request(url, headers={"Host": host} if host else {})
    try:
        with urllib.request.urlopen(request, timeout=60) as response:
            return response.status, response.read().decode()
    except urllib.error.HTTPError as error:
        return error.code, error.read().decode()


def test_a_sessions_explorer_is_released_when_the_session_ends(served, browser):
    """Three GETs of the page (sessions whose page never connects) and a tab opened and closed:
    once the server has discarded their sessions, nothing keeps their Explorers (before, Panel's
    registry of JavaScript links kept each one, 9 to 12 MB, for good)."""
    server, explorers = served
    url = f"http://localhost:{server.port}/"
    for _ in range(3):
        assert _get(url)[0] == 200
    page = driver.open_explorer(browser, url)
    page.close()
    assert len(explorers) >= 4  # (a browser may make one more session as it loads the page)
    deadline = time.monotonic() + 120
    while _on_loop(server, lambda: len(server.get_sessions("/"))) or any(ref() is not None for ref in explorers):
        assert time.monotonic() < deadline, (
            f"{len(server.get_sessions('/'))} sessions, {sum(ref() is not None for ref in explorers)} explorers left")
        time.sleep(0.2)
        _on_loop(server, gc.collect)
    assert all(ref() is None for ref in explorers)


def test_requests_for_another_host_are_refused(served):
    """Only the served host name: a request whose Host header names another one (a page that
    made a name of its own resolve here) is refused before a session is made."""
    server, explorers = served
    url = f"http://localhost:{server.port}/"
    for host in ("evil.example", f"evil.example:{server.port}", f"localhost.evil.example:{server.port}",
                 f"localhost:{server.port + 1}"):
        status, body = _get(url, host)
        assert status == 403 and f"localhost:{server.port} only" in body, (host, status, body[:200])
        assert _get(f"http://localhost:{server.port}/ws", host)[0] == 403  # the websocket's address too
    assert explorers == [] and _on_loop(server, lambda: len(server.get_sessions("/"))) == 0
    status, body = _get(url)  # the served name: the page
    assert status == 200 and "fuzzyftc explore" in body and len(explorers) == 1

"""`fuzzyftc reproduce` end to end, and report.html opened in headless Chromium (Playwright)."""

import json

import pytest
from playwright.sync_api import sync_playwright
from typer.testing import CliRunner

from fuzzyftc.cli import app

CHROMIUM = "/usr/bin/chromium"  # Debian's package (scripts/system-packages.sh), never a downloaded browser
CHROMIUM_ARGS = ["--no-sandbox", "--disable-gpu", "--disable-quic", "--no-first-run",
                 "--disable-background-networking", "--disable-component-update", "--disable-sync"]


@pytest.fixture(scope="module")
def reproduction(tmp_path_factory):
    out = tmp_path_factory.mktemp("reproduce")
    res = CliRunner().invoke(app, ["reproduce", "--out", str(out)])
    assert res.exit_code == 0, res.output
    return out


def test_reproduce_writes_every_case(reproduction):
    for case in ("paper-case1", "paper-case2", "paper-case3"):
        for name in ("trajectory.csv", "trajectory.parquet", "metrics.json", "figure.png", "scenario.toml"):
            assert (reproduction / case / name).stat().st_size > 0, (case, name)
    summary = json.loads((reproduction / "summary.json").read_text())
    assert {c["case"] for c in summary["claims"]} == {"paper-case1", "paper-case2", "paper-case3"}
    assert summary["sweep"]["best"]["K"] == [0.5625, 1.5] and summary["sweep"]["best"]["Q"] == 10.0, (
        "the presets' K, Q must be the ones the A2 study chooses")
    ids = {a["id"] for a in summary["alternatives"]}
    assert {"A1", "A4", "A5", "A6", "A7", "A8", "A12"} <= ids


def test_report_in_headless_chromium(reproduction):
    html = (reproduction / "report.html").read_text()
    assert "src=\"data:image/png;base64," in html and "src=\"http" not in html  # self-contained
    with sync_playwright() as p:
        browser = p.chromium.launch(executable_path=CHROMIUM, headless=True, args=CHROMIUM_ARGS)
        page = browser.new_page()
        page.goto((reproduction / "report.html").as_uri())
        images = page.evaluate(
            "Array.from(document.images).map(i => [i.alt, i.complete, i.naturalWidth, i.naturalHeight])")
        assert len(images) == 4  # three case figures and the K, Q map
        for alt, complete, width, height in images:
            assert complete and width > 100 and height > 100, alt
        claims = page.evaluate(
            "Array.from(document.querySelectorAll('#claims + table tbody tr')).map("
            "r => Array.from(r.cells).map(c => c.innerText))")
        cases = {row[0] for row in claims}
        assert cases == {"paper-case1", "paper-case2", "paper-case3"}
        assert all(row[-1] in ("holds", "does not hold") for row in claims)
        register = page.evaluate(
            "Array.from(document.querySelectorAll('#register + table tbody tr')).map(r => r.cells[0].innerText)")
        assert register == [f"A{i}" for i in range(1, 14)]
        browser.close()

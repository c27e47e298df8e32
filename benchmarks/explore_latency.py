"""Latency of `fuzzyftc explore`: from the release of a slider to the redrawn plots, in Chromium.

Starts `fuzzyftc explore paper-case3 --port 0 --no-browser`, opens it in headless Chromium
(Playwright, Debian's `chromium`), drags the fault-magnitude slider (`faults.0.value`, the bias of
Table 6) back and forth, and takes, in the page, the time of the pointer's release and the time
when the new data of run A and run B has been applied to the document and a frame has been
painted (the first task after the next animation frame). Prints every latency, the median and
the maximum, and writes benchmarks/results/explore_latency.json.

    python benchmarks/explore_latency.py [--repeats N] [--screenshot PNG]

``--screenshot`` saves the page (1600 x 1000) once its first runs are drawn, before the drags
(docs/explorer.png is taken so).

The functions are shared with tests/test_explore.py, which drives the same page.
"""

from __future__ import annotations

import json
import os
import re
import statistics
import subprocess
import sys
import threading
import time
from pathlib import Path

CHROMIUM = "/usr/bin/chromium"  # Debian's package (scripts/system-packages.sh), never a downloaded browser
CHROMIUM_ARGS = ["--headless", "--no-sandbox", "--disable-gpu", "--disable-background-networking",
                 "--disable-component-update", "--disable-sync", "--no-first-run"]
SLIDER = ".explore-a-faults-0-value"

# Installed in the page: release times of the pointer, and the times at which a frame was painted
# after new data of the runs' sources arrived.
PROBE = """() => {
  const probe = window.__explore_probe = {released: [], drawn: []};
  document.addEventListener('pointerup', () => probe.released.push(performance.now()), true);
  const documents = window.Bokeh.documents;
  documents[documents.length - 1].on_change((event) => {
    const name = event.model && event.model.name;
    if ((name === 'trace-A' || name === 'trace-B') && event.attr === 'data') {
      requestAnimationFrame(() => setTimeout(() => probe.drawn.push(performance.now()), 0));
    }
  });
}"""


def start_explorer(*args: str, timeout: float = 240.0):
    """Start ``fuzzyftc explore ARGS --port 0 --no-browser``; return ``(process, url)``."""
    command = [str(Path(sys.executable).parent / "fuzzyftc"), "explore", *args, "--port", "0", "--no-browser"]
    process = subprocess.Popen(command, stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True)
    found: list[str] = []
    lines: list[str] = []

    def read():
        for line in process.stdout:
            lines.append(line)
            match = re.search(r"serving (http://\S+)", line)
            if match and not found:
                found.append(match.group(1))

    threading.Thread(target=read, daemon=True).start()
    deadline = time.monotonic() + timeout
    while not found:
        if process.poll() is not None or time.monotonic() > deadline:
            process.kill()
            raise RuntimeError("fuzzyftc explore did not start:\n" + "".join(lines[-30:]))
        time.sleep(0.1)
    return process, found[0]


def open_explorer(browser, url: str):
    """A new page of the explorer, once its first runs are drawn."""
    page = browser.new_page(viewport={"width": 1600, "height": 1000})
    page.goto(url)
    page.wait_for_function(
        "() => { const d = window.Bokeh && Bokeh.documents[Bokeh.documents.length - 1];"
        " const s = d && d.get_model_by_name('trace-A'); return s && s.data.t.length > 0; }", timeout=120_000)
    return page


def open_section(page, title: str) -> None:
    """Open the sidebar's tab ``title`` ("faults", "controller A", "sim", ...)."""
    page.locator(".explore-sidebar .bk-tab").filter(has_text=re.compile(f"^{re.escape(title)}$")).click()


def source_column(page, source: str, column: str) -> list[float]:
    """A column of one of the page's data sources (``trace-A``, ``trace-B``, ``trace-reference``)."""
    return page.evaluate(
        "([source, column]) => { const d = Bokeh.documents[Bokeh.documents.length - 1];"
        " return Array.from(d.get_model_by_name(source).data[column]); }", [source, column])


def drag_slider(page, css: str, dx: float) -> None:
    """Press the slider's handle, move it ``dx`` pixels and release it."""
    handle = page.locator(f"{css} .noUi-handle")
    box = handle.bounding_box()
    x, y = box["x"] + box["width"] / 2, box["y"] + box["height"] / 2
    page.mouse.move(x, y)
    page.mouse.down()
    page.mouse.move(x + dx, y, steps=4)
    page.mouse.up()


def measure_latency(page, repeats: int = 8, css: str = SLIDER) -> list[float]:
    """Drag the slider ``repeats`` times; the milliseconds from each release to the painted frame."""
    page.evaluate(PROBE)
    latencies = []
    for k in range(repeats):
        page.evaluate("() => { window.__explore_probe.released = []; window.__explore_probe.drawn = []; }")
        drag_slider(page, css, 25 if k % 2 == 0 else -25)
        # both runs' sources arrive in one patch: wait for both frames, then a little for stragglers
        page.wait_for_function("() => window.__explore_probe.drawn.length >= 2", timeout=30_000)
        page.wait_for_timeout(150)
        released, drawn = page.evaluate("() => [window.__explore_probe.released, window.__explore_probe.drawn]")
        latencies.append(max(drawn) - released[-1])
    return latencies


def main(repeats: int, screenshot: str | None = None) -> dict:
    from playwright.sync_api import sync_playwright

    load_before = os.getloadavg()[0]
    process, url = start_explorer("paper-case3")
    try:
        with sync_playwright() as playwright:
            browser = playwright.chromium.launch(executable_path=CHROMIUM, args=CHROMIUM_ARGS)
            page = open_explorer(browser, url)
            if screenshot:
                page.wait_for_timeout(1000)  # the metrics table and the legend
                page.screenshot(path=screenshot)
            latencies = measure_latency(page, repeats)
            browser.close()
    finally:
        process.terminate()
        process.wait(timeout=30)
    load = (load_before, os.getloadavg()[0])
    summary = {"scenario": "paper-case3", "runs_per_change": 2, "latencies_ms": latencies,
               "median_ms": statistics.median(latencies), "max_ms": max(latencies), "cpus": os.cpu_count(),
               "load_average_1min_before_after": load}
    print("release of the fault-magnitude slider -> redrawn plots (runs A and B of paper-case3):")
    print("  " + ", ".join(f"{v:.0f}" for v in latencies) + " ms")
    print(f"  median {summary['median_ms']:.0f} ms, max {summary['max_ms']:.0f} ms (target: <= 150 ms); "
          f"load average {load[0]:.1f} before, {load[1]:.1f} after, on {os.cpu_count()} cores")
    out = Path(__file__).parent / "results" / "explore_latency.json"
    out.write_text(json.dumps(summary, indent=2) + "\n")
    return summary


if __name__ == "__main__":
    count = int(sys.argv[sys.argv.index("--repeats") + 1]) if "--repeats" in sys.argv else 10
    main(count, sys.argv[sys.argv.index("--screenshot") + 1] if "--screenshot" in sys.argv else None)

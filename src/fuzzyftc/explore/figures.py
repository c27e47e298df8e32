"""The explorer's figure: the paper's eight panels (Figs. 3-5) in Bokeh, for two runs at once.

The panels are those of :mod:`fuzzyftc.plotting`: per subsystem ``i`` (a column), the output
``y_i`` against ``y_di``, the velocity ``x_i2`` against ``y_di'``, the tracking error ``e_i`` with
the recovery band, and the commanded torque ``u_i`` with the applied ``u_i^f``; run A and run B
(the second controller) are drawn on the same axes, with one legend above the panels. Each run
is one ``ColumnDataSource`` named ``trace-A`` / ``trace-B`` whose columns are replaced after every
run, so that the browser only receives new arrays: each signal's min-max envelope, two points per
pixel column (:func:`envelope`), with the axes fitted here (:meth:`EightPanels.fit_ranges`).
"""

from __future__ import annotations

import math
import string
from collections import defaultdict
from functools import partial
from typing import Any

import numpy as np
from bokeh.layouts import gridplot
from bokeh.models import BoxAnnotation, ColumnDataSource, Legend, LegendItem, NoOverlap, Range1d, Span

#: Width of one panel in pixels (its plotting area is narrower: the axes take the rest).
PANEL_WIDTH = 500
#: Samples per signal sent to the browser: two per pixel column of a panel. A longer run is drawn
#: as a min-max envelope of this many points, so that peaks and chattering stay visible; a panel
#: cannot show more (zooming in shows the envelope; the exports hold every sample).
MAX_POINTS = 2 * PANEL_WIDTH
#: Width of every line in pixels: Skia rasterises a stroke of at most one pixel as a hairline,
#: several times faster than a wider one (~15 ms less per update for the eight panels here).
LINE_WIDTH = 1.0

RUN_STYLE = {  # line colours: commanded and applied torque, and the signals of each run
    "A": {"color": "#1f77b4", "applied": "#ff7f0e"},
    "B": {"color": "#2ca02c", "applied": "#9467bd"},
}
REFERENCE_COLOR = "#d62728"


def envelope(t: np.ndarray, columns: dict[str, np.ndarray], max_points: int = MAX_POINTS):
    """Shorten ``(K,)`` signals to at most ``max_points`` samples for drawing.

    Up to ``max_points`` samples are returned unchanged. Beyond, the samples are cut into
    buckets of ``ceil(K / (max_points // 2))`` consecutive samples (the last one may be shorter),
    and each bucket is drawn as two points at its first and last time: its minimum and its
    maximum, in the order they occur. Every sample's extremes are kept, the last sample's time too.

    Returns
    -------
    t : (M,) array
    columns : dict of (M,) arrays
    """
    count = t.size
    if count <= max_points:
        return t, columns
    width = math.ceil(count / (max_points // 2))
    buckets = math.ceil(count / width)
    pad = buckets * width - count  # the last bucket repeats its last sample (extremes unchanged)
    times = np.pad(t, (0, pad), mode="edge").reshape(buckets, width)
    t_out = np.column_stack([times[:, 0], times[:, -1]]).ravel()
    rows = np.arange(buckets)
    out = {}
    for name, values in columns.items():
        block = np.pad(values, (0, pad), mode="edge").reshape(buckets, width)
        low, high = np.argmin(block, axis=1), np.argmax(block, axis=1)
        first = np.where(low <= high, block[rows, low], block[rows, high])
        second = np.where(low <= high, block[rows, high], block[rows, low])
        out[name] = np.column_stack([first, second]).ravel()
    return t_out, out


def _follow_visible(lines: list, attr: str, old: bool, new: bool) -> None:
    """A legend proxy was shown or hidden (a click on its entry): so are the lines it stands for."""
    for line in lines:
        line.visible = new


def data_extent(arrays: list[np.ndarray], padding: float = 0.1, default_span: float = 2.0):
    """``(start, end)`` of a range showing the finite values of ``arrays``, as BokehJS's
    ``DataRange1d`` pads them (``range_padding`` 0.1 of the span, split between both ends; a
    span of ``default_span`` around a constant); None when there is no finite value."""
    finite = [values[np.isfinite(values)] for values in arrays]
    finite = [values for values in finite if values.size]
    if not finite:
        return None
    low = float(min(values.min() for values in finite))
    high = float(max(values.max() for values in finite))
    span = default_span + 0.001 if high == low else (high - low) * (1.0 + padding)
    center = (high + low) / 2.0
    return center - span / 2.0, center + span / 2.0


def run_columns(result) -> dict[str, np.ndarray]:
    """The columns a run's source holds: ``t``, ``y{i}``, ``v{i}``, ``e{i}``, ``u{i}``, ``ua{i}``."""
    plant = result.plant
    columns = {}
    for i in range(plant.q):
        off = plant.offsets[i]
        columns[f"y{i + 1}"] = result.x[:, off]
        if plant.orders[i] > 1:
            columns[f"v{i + 1}"] = result.x[:, off + 1]
        columns[f"e{i + 1}"] = result.error[:, i]
        columns[f"u{i + 1}"] = result.u[:, i]
        columns[f"ua{i + 1}"] = result.ua[:, i]
    t, columns = envelope(result.t, columns)
    return {"t": t, **columns}


def reference_columns(result) -> dict[str, np.ndarray]:
    """``t``, ``yd{i}`` and ``ydd{i}`` (the reference and its derivative) at the run's samples."""
    derivative = result.reference(1)
    columns = {}
    for i in range(result.plant.q):
        columns[f"yd{i + 1}"] = result.yd[:, i]
        columns[f"ydd{i + 1}"] = derivative[:, i]
    t, columns = envelope(result.t, columns)
    return {"t": t, **columns}


class EightPanels:
    """The Bokeh grid of a plant's panels with the sources of runs A and B and the reference.

    Parameters
    ----------
    plant : Plant
        Fixes the number of columns (one per subsystem) and the units.
    width, height : int
        Size of one panel in pixels.

    Attributes
    ----------
    layout : bokeh GridPlot
        The panels, with their toolbar.
    legend : bokeh figure
        The legend of every panel, a strip to show above them.
    """

    def __init__(self, plant, width: int = PANEL_WIDTH, height: int = 185):
        from bokeh.plotting import figure

        self.plant = plant
        q = plant.q
        names = ["t"] + [
            f"{signal}{i + 1}"
            for i in range(q)
            for signal in ("y", "v", "e", "u", "ua")
            if signal != "v" or plant.orders[i] > 1
        ]
        self.sources = {
            label: ColumnDataSource({name: [] for name in names}, name=f"trace-{label}") for label in RUN_STYLE
        }
        self.reference = ColumnDataSource(
            {name: [] for name in ["t"] + [f"{signal}{i + 1}" for i in range(q) for signal in ("yd", "ydd")]},
            name="trace-reference",
        )
        self.fault_spans: list[Span] = []
        self.bands: list[BoxAnnotation] = []
        self.renderers: dict[str, list] = {label: [] for label in RUN_STYLE}
        self.proxies: dict[str, Any] = {}  # legend entry -> its proxy line
        legend: dict[str, list] = defaultdict(list)  # entry -> the lines it stands for, in every panel
        letters = iter(string.ascii_uppercase)
        rows = []
        self.x_range = Range1d(0.0, 1.0)  # shared by the panels; every range is fitted here (fit_ranges)
        #: each range with the (source, column) pairs it must show
        self.extents: list[tuple[Range1d, list[tuple[ColumnDataSource, str]]]] = [
            (self.x_range, [(self.sources[label], "t") for label in RUN_STYLE])
        ]
        self._fitted: dict[str, tuple[float, float]] = {}  # range id -> what fit_ranges set last
        for row in ("y", "v", "e", "u"):
            panels: list = []
            for i in range(q):
                n = i + 1
                off = plant.offsets[i]
                letter = next(letters) if q == 2 else ""
                if row == "v" and plant.orders[i] < 2:
                    panels.append(None)
                    continue
                fig = figure(
                    width=width,
                    height=height,
                    tools="pan,box_zoom,wheel_zoom,reset,save",
                    x_range=self.x_range,
                    y_range=Range1d(0.0, 1.0),
                )
                shown: list[tuple[ColumnDataSource, str]] = []
                self.extents.append((fig.y_range, shown))
                name = {
                    "y": plant.state_names[off],
                    "v": plant.state_names[off + 1] if plant.orders[i] > 1 else "",
                    "e": f"e{n}",
                    "u": plant.input_names[i],
                }[row]
                unit = plant.units.get(name) or (plant.units.get(plant.state_names[off], "") if row == "e" else "")
                fig.yaxis.axis_label = f"{name} [{unit}]" if unit else name
                fig.title.text = (f"({letter}) " if letter else "") + {
                    "y": f"y{n} against y_d{n}",
                    "v": f"{name} against y_d{n}'",
                    "e": f"tracking error e{n}",
                    "u": f"u{n} commanded and applied",
                }[row]
                if row in ("y", "v"):
                    reference = f"yd{n}" if row == "y" else f"ydd{n}"
                    drawn = fig.line(
                        "t",
                        reference,
                        source=self.reference,
                        color=REFERENCE_COLOR,
                        line_dash="dashed",
                        line_width=LINE_WIDTH,
                    )
                    legend["desired"].append(drawn)
                    shown.append((self.reference, reference))
                if row == "e":
                    band = BoxAnnotation(bottom=-0.05, top=0.05, fill_color="#2ca02c", fill_alpha=0.12)
                    fig.add_layout(band)
                    self.bands.append(band)
                    fig.add_layout(Span(location=0.0, dimension="width", line_color="#999999", line_width=0.8))
                for label, style in RUN_STYLE.items():
                    source = self.sources[label]
                    column = {"y": f"y{n}", "v": f"v{n}", "e": f"e{n}", "u": f"u{n}"}[row]
                    drawn = fig.line("t", column, source=source, color=style["color"], line_width=LINE_WIDTH)
                    legend[label].append(drawn)
                    self.renderers[label].append(drawn)
                    shown.append((source, column))
                    if row == "u":
                        drawn = fig.line(
                            "t", f"ua{n}", source=source, color=style["applied"], line_width=LINE_WIDTH, alpha=0.85
                        )
                        legend[f"{label} applied"].append(drawn)
                        self.renderers[label].append(drawn)
                        shown.append((source, f"ua{n}"))
                span = Span(
                    location=0.0,
                    dimension="height",
                    line_color="#444444",
                    line_dash="dotted",
                    line_width=1.0,
                    visible=False,
                )
                fig.add_layout(span)
                self.fault_spans.append(span)
                if row == "u":
                    fig.xaxis.axis_label = "t [s]"
                # tick labels along the axis: the axis is then as wide as a line of text whatever
                # the numbers, and new data does not make BokehJS lay out the page again (~50 ms)
                fig.yaxis.major_label_orientation = "vertical"
                fig.yaxis.major_label_policy = NoOverlap()
                fig.yaxis.ticker.desired_num_ticks = 5
                panels.append(fig)
            rows.append(panels)
        self.legend = self._legend_strip(legend, q * width)
        self.layout = gridplot(rows, toolbar_location="right", merge_tools=True)

    def _legend_strip(self, entries: dict[str, list], width: int):
        """The legend of every panel, as a strip above them: an entry per kind of line.

        Its entries draw proxies, lines of the same style on a source that never changes, in a
        plot of their own: BokehJS re-renders a legend's entries whenever a model they refer to
        (recursively) changes, and repaints a plot's every renderer (a forced style
        recalculation each, ~0.7 ms here) at each change of its data; a legend in the panels
        would cost both at every new run. Clicking an entry hides its proxy, and the server hides
        the lines it stands for in every panel.
        """
        from bokeh.plotting import figure

        strip = figure(
            width=width,
            height=30,
            toolbar_location=None,
            x_range=Range1d(0.0, 1.0),
            y_range=Range1d(0.0, 1.0),
            min_border=0,
            outline_line_color=None,
        )
        strip.axis.visible = False
        strip.grid.visible = False
        items = []
        for name, lines in entries.items():
            glyph = lines[0].glyph
            proxy = strip.line(
                [2.0],  # one point (BokehJS draws no legend glyph for a renderer without data), out of view
                [2.0],
                color=glyph.line_color,
                line_dash=glyph.line_dash,
                line_width=glyph.line_width,
                alpha=glyph.line_alpha,
            )
            proxy.on_change("visible", partial(_follow_visible, lines))
            self.proxies[name] = proxy
            items.append(LegendItem(label=name, renderers=[proxy]))
        strip.add_layout(
            Legend(
                items=items,
                location="center_left",
                orientation="horizontal",
                click_policy="hide",
                label_text_font_size="9pt",
                border_line_color=None,
                background_fill_alpha=0.0,
                margin=0,
                padding=4,
            )
        )
        return strip

    def show_run(self, label: str, result) -> None:
        """Draw ``result`` as run ``label`` (None: clear it)."""
        source = self.sources[label]
        if result is None:
            source.data = {name: [] for name in source.data}
            return
        columns = run_columns(result)
        current = source.data
        if current.keys() == columns.keys() and np.array_equal(current["t"], columns["t"]):
            # the same times (most edits): the other columns only, as one update of the source
            # (each column is a message of its own to the browser)
            current.update({name: values for name, values in columns.items() if name != "t"})
        else:
            source.data = columns

    def show_reference(self, result) -> None:
        """The reference of ``result``'s samples; sent only when it changed (most edits keep it)."""
        columns = reference_columns(result)
        current = self.reference.data
        if all(name in current and np.array_equal(current[name], values) for name, values in columns.items()):
            return
        self.reference.data = columns

    def fit_ranges(self) -> None:
        """Fit every axis to the data it shows, as a ``DataRange1d`` would in the browser.

        Fitted here, the ranges arrive with the data: the browser neither computes them nor sends
        them back (eight messages per update). A range the user has zoomed or panned (it no longer
        holds what was set last) keeps their view; the reset tool returns to the data's extent.
        """
        for axis, columns in self.extents:
            arrays = [np.asarray(source.data[column], dtype=float) for source, column in columns]
            extent = data_extent(arrays)
            if extent is None:
                continue
            shown = (axis.start, axis.end)
            automatic = shown in (self._fitted.get(axis.id, (0.0, 1.0)), (axis.reset_start, axis.reset_end))
            axis.reset_start, axis.reset_end = extent
            if automatic:
                axis.start, axis.end = extent
                self._fitted[axis.id] = extent

    def show_settings(self, scenario) -> None:
        """The fault time (a dotted vertical line) and the recovery band of ``scenario``."""
        fault_time = scenario.metrics.fault_time
        for span in self.fault_spans:
            span.visible = fault_time is not None
            if fault_time is not None:
                span.location = float(fault_time)
        band = float(scenario.metrics.band)
        for box in self.bands:
            box.bottom, box.top = -band, band

    def show_compare(self, visible: bool) -> None:
        for name, proxy in self.proxies.items():
            if name.startswith("B"):
                proxy.visible = visible
        for renderer in self.renderers["B"]:
            renderer.visible = visible

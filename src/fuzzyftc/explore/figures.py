"""The explorer's figure: the paper's eight panels (Figs. 3-5) in Bokeh, for two runs at once.

The panels are those of :mod:`fuzzyftc.plotting`: per subsystem ``i`` (a column), the output
``y_i`` against ``y_di``, the velocity ``x_i2`` against ``y_di'``, the tracking error ``e_i`` with
the recovery band, and the commanded torque ``u_i`` with the applied ``u_i^f``; run A and run B
(the second controller) are drawn on the same axes. Each run is one ``ColumnDataSource`` named
``trace-A`` / ``trace-B`` whose data is replaced after every run, so that the browser only
receives new arrays.
"""

from __future__ import annotations

import math
import string

import numpy as np
from bokeh.layouts import gridplot
from bokeh.models import BoxAnnotation, ColumnDataSource, Span

#: Samples per signal sent to the browser; a longer run is drawn as a min-max envelope of
#: this many points, so that peaks and chattering stay visible.
MAX_POINTS = 4000

RUN_STYLE = {  # line colours: commanded and applied torque, and the signals of each run
    "A": {"color": "#1f77b4", "applied": "#ff7f0e"},
    "B": {"color": "#2ca02c", "applied": "#9467bd"},
}
REFERENCE_COLOR = "#d62728"


def envelope(t: np.ndarray, columns: dict[str, np.ndarray], max_points: int = MAX_POINTS):
    """Shorten ``(K,)`` signals to at most ``max_points`` samples for drawing.

    Up to ``max_points`` samples are returned unchanged. Beyond, the samples are cut into
    ``max_points // 2`` buckets of equal length, and each bucket is drawn as two points at its
    first and last time: its minimum and its maximum, in the order they occur.

    Returns
    -------
    t : (M,) array
    columns : dict of (M,) arrays
    """
    count = t.size
    if count <= max_points:
        return t, columns
    width = math.ceil(count / (max_points // 2))
    buckets = count // width  # the samples past the last full bucket are dropped (< width)
    used = buckets * width
    times = t[:used].reshape(buckets, width)
    t_out = np.column_stack([times[:, 0], times[:, -1]]).ravel()
    out = {}
    for name, values in columns.items():
        block = values[:used].reshape(buckets, width)
        low, high = np.argmin(block, axis=1), np.argmax(block, axis=1)
        rows = np.arange(buckets)
        first = np.where(low <= high, block[rows, low], block[rows, high])
        second = np.where(low <= high, block[rows, high], block[rows, low])
        out[name] = np.column_stack([first, second]).ravel()
    return t_out, out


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
    """

    def __init__(self, plant, width: int = 500, height: int = 185):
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
        letters = iter(string.ascii_uppercase)
        rows = []
        x_range = None
        for row in ("y", "v", "e", "u"):
            panels: list = []
            for i in range(q):
                n = i + 1
                off = plant.offsets[i]
                letter = next(letters) if q == 2 else ""
                if row == "v" and plant.orders[i] < 2:
                    panels.append(None)
                    continue
                shared: dict = {"x_range": x_range} if x_range is not None else {}
                fig = figure(width=width, height=height, tools="pan,box_zoom,wheel_zoom,reset,save", **shared)
                x_range = fig.x_range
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
                    fig.line(
                        "t",
                        reference,
                        source=self.reference,
                        color=REFERENCE_COLOR,
                        line_dash="dashed",
                        line_width=1.2,
                        legend_label="desired",
                    )
                if row == "e":
                    band = BoxAnnotation(bottom=-0.05, top=0.05, fill_color="#2ca02c", fill_alpha=0.12)
                    fig.add_layout(band)
                    self.bands.append(band)
                    fig.add_layout(Span(location=0.0, dimension="width", line_color="#999999", line_width=0.8))
                for label, style in RUN_STYLE.items():
                    source = self.sources[label]
                    column = {"y": f"y{n}", "v": f"v{n}", "e": f"e{n}", "u": f"u{n}"}[row]
                    drawn = [
                        fig.line(
                            "t",
                            column,
                            source=source,
                            color=style["color"],
                            line_width=1.1,
                            legend_label=f"{label} commanded" if row == "u" else label,
                        )
                    ]
                    if row == "u":
                        drawn.append(
                            fig.line(
                                "t",
                                f"ua{n}",
                                source=source,
                                color=style["applied"],
                                line_width=1.0,
                                alpha=0.85,
                                legend_label=f"{label} applied",
                            )
                        )
                    self.renderers[label].extend(drawn)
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
                # one legend per row (drawing a legend is a good part of a panel's redraw)
                fig.legend.visible = i == 0
                fig.legend.location = "top_right"
                fig.legend.click_policy = "hide"
                fig.legend.label_text_font_size = "8pt"
                fig.legend.background_fill_alpha = 0.6
                fig.legend.spacing = 0
                fig.legend.padding = 2
                if row == "u":
                    fig.xaxis.axis_label = "t [s]"
                panels.append(fig)
            rows.append(panels)
        self.layout = gridplot(rows, toolbar_location="right", merge_tools=True)

    def show_run(self, label: str, result) -> None:
        """Draw ``result`` as run ``label`` (None: clear it)."""
        source = self.sources[label]
        if result is None:
            source.data = {name: [] for name in source.data}
            return
        source.data = run_columns(result)

    def show_reference(self, result) -> None:
        """The reference of ``result``'s samples; sent only when it changed (most edits keep it)."""
        columns = reference_columns(result)
        current = self.reference.data
        if all(name in current and np.array_equal(current[name], values) for name, values in columns.items()):
            return
        self.reference.data = columns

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
        for renderer in self.renderers["B"]:
            renderer.visible = visible

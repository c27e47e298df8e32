"""One browser tab of ``fuzzyftc explore``: its own scenario, controls and runs (one Panel session).

The tab keeps the scenario as the user has typed it (a raw mapping, as read from TOML), and
after every edit applies it as ``fuzzyftc run --set KEY=VALUE`` would
(:func:`~fuzzyftc.scenarios.loader.apply_overrides`, then
:func:`~fuzzyftc.scenarios.loader.validate_scenario`). While the mapping is invalid the schema's
messages stand beside the keys they name and the plots keep showing the last valid scenario;
once it validates, run A (the scenario's controller) and run B (the same scenario with the
second controller) start on worker threads (the compiled loop releases the GIL), never on the
server's event loop that every tab shares: a run's cost is estimated before it starts
(:func:`~fuzzyftc.simulation.engine.estimated_cost`) and refused above ``MAX_COST``; cheap runs
go to threads of their own (``QUICK_COST``), so that one tab's long runs never hold up another
tab's edits. Long runs show their progress and a button that cancels them. The results replace
the plotted data, the metrics table and what the export buttons write. When the tab's session
ends, its runs are cancelled and what Panel keeps for its widgets is released.
"""

from __future__ import annotations

import copy
import functools
import html
import io
import math
import os
import re
import threading
from collections import defaultdict
from concurrent.futures import Future, ThreadPoolExecutor
from functools import partial
from typing import Any, cast, get_args, get_origin

import panel as pn
from panel.models import HTML
from pydantic import BaseModel

from ..controllers import DEFAULT_KIND, controller_kinds, get_controller
from ..plants import get_plant
from ..scenarios.loader import ScenarioError, apply_overrides, dump_scenario, scenario_to_dict, validate_scenario
from ..scenarios.model import ACTUATOR_FAULT_FIELDS, ActuatorFaultConfig, Scenario
from ..simulation import RunControl
from ..simulation.engine import compile_scenario, estimated_cost, run_compiled
from ..simulation.result import metrics_row
from .controls import FieldControl, MessageSlot, field_default, make_control, message_pane, release_links
from .figures import EightPanels

LABEL = "scenario"  # what the schema's messages start with ("scenario: sim.T = ...")
RUNS = ("A", "B")
#: Sections open when the page loads; the others are listed after them, closed, in schema order.
OPEN_SECTIONS = ("faults", "controller", "sim")
#: What "add" appends to a list section: an entry that changes nothing until edited.
NEW_ITEMS = {
    "faults": {"kind": "bias", "target": "all", "start": 0.0, "value": 0.0},
    "sensor_faults": {"kind": "bias", "target": "all", "start": 0.0, "value": 0.0},
}
#: Kind-specific fields of list entries: only the fields of the entry's kind are shown.
KIND_FIELDS: dict[type[BaseModel], dict[str, tuple[set[str], set[str]]]] = {ActuatorFaultConfig: ACTUATOR_FAULT_FIELDS}
#: Steps a run may have here: the loop draws the disturbance of every step before it starts.
MAX_STEPS = 10_000_000
#: The most one run may cost (:func:`~fuzzyftc.simulation.engine.estimated_cost`, evaluations
#: of one fuzzy rule): 10 to 30 s of one core of the project's machine.
MAX_COST = 40_000_000_000
#: Runs that cost at most this (about 0.1 s; ``paper-case3`` costs 1.4e7) run on the quick
#: threads, the others on the long ones with progress and cancel: a tab's long runs then never
#: keep another tab's short ones waiting for a thread.
QUICK_COST = 150_000_000
#: Samples a run keeps; a longer run logs every d-th sample (its metrics still use every one).
KEPT_SAMPLES = 200_000
METRICS_CSS = """
table { border-collapse: collapse; width: 100%; }
th, td { padding: 2px 10px; text-align: right; border-bottom: 1px solid #eee; font-variant-numeric: tabular-nums; }
thead th { border-bottom: 1px solid #999; }
"""
_KEY = re.compile(r"([A-Za-z_]\w*(?:\.[A-Za-z_]\w*|\[\d+\])*)")

_pools: dict[str, ThreadPoolExecutor] = {}
_pools_lock = threading.Lock()


def _workers(lane: str) -> ThreadPoolExecutor:
    """The server's threads for the ``"quick"`` or the ``"long"`` runs (each shared by every tab)."""
    with _pools_lock:
        if lane not in _pools:
            _pools[lane] = ThreadPoolExecutor(
                max_workers=max(2, os.cpu_count() or 2), thread_name_prefix=f"fuzzyftc-{lane}-run"
            )
        return _pools[lane]


def run_scenario(scenario: Scenario, control: RunControl | None = None):
    """Run ``scenario`` as :func:`fuzzyftc.simulate` does, keeping at most ``KEPT_SAMPLES`` samples."""
    log_every = max(1, math.ceil((scenario.sim.steps + 1) / KEPT_SAMPLES))
    return run_compiled(compile_scenario(scenario), log_every, control)


def lookup(tree: Any, key: str) -> tuple[bool, Any]:
    """``(found, value)`` of a dotted key (``faults.0.value``) in nested mappings and lists."""
    node = tree
    for part in key.split("."):
        if isinstance(node, dict) and part in node:
            node = node[part]
        elif isinstance(node, list) and part.isdigit() and int(part) < len(node):
            node = node[int(part)]
        else:
            return False, None
    return True, node


def _same_kinds(raw: Any, resolved: Any, key: str) -> bool:
    """Whether every table on the way to ``key`` has the same ``kind`` in both trees (a resolved
    value of another controller or fault kind is not this one's)."""
    parts = key.split(".")
    for depth in range(len(parts)):
        found_raw, a = lookup(raw, ".".join(parts[:depth])) if depth else (True, raw)
        found_resolved, b = lookup(resolved, ".".join(parts[:depth])) if depth else (True, resolved)
        if (
            found_raw
            and found_resolved
            and isinstance(a, dict)
            and isinstance(b, dict)
            and "kind" in a
            and a["kind"] != b.get("kind")
        ):
            return False
    return True


def message_key(line: str) -> str:
    """The dotted key a message of the schema names (``faults[0].rho`` -> ``faults.0.rho``)."""
    match = _KEY.match(line)
    return re.sub(r"\[(\d+)\]", r".\1", match.group(1)) if match else ""


def _format_metric(value: Any) -> str:
    if value is None or (isinstance(value, float) and math.isnan(value)):  # none, or none in a frame
        return "—"
    if isinstance(value, bool):
        return "yes" if value else "no"
    if isinstance(value, float):
        return f"{value:.6g}"
    return str(value)


class LiveMarkup:
    """HTML text that changes at every run, as a bare markup model (Panel's ``HTML``).

    A Bokeh ``Div`` whose text changes makes BokehJS lay out the whole page again (each of the
    eight panels measures its axes and legends, ~30 ms per update here); Panel's ``HTML`` model
    replaces its inner HTML and leaves the layout to the browser.

    Parameters
    ----------
    **options
        The model's properties (``css_classes``, ``styles``, ...).
    """

    def __init__(self, **options):
        self.model = HTML(text="", run_scripts=False, **options)

    @property
    def text(self) -> str:
        return html.unescape(self.model.text)

    @text.setter
    def text(self, markup: str) -> None:
        self.model.text = html.escape(markup)  # the model holds escaped markup (as Panel's panes send it)


def _guarded(method):
    """An edit's handler that reports what it raised instead of leaving the tab half updated."""

    @functools.wraps(method)
    def handler(self, *args, **kwargs):
        try:
            return method(self, *args, **kwargs)
        except Exception as exc:  # nothing an edit does may take the tab down
            self.general.set_message(f"internal error while applying the edit: {type(exc).__name__}: {exc}")

    return handler


class Explorer:
    """The explorer of one browser tab.

    Parameters
    ----------
    raw : dict
        The scenario as read from TOML with the command line's overrides (it must validate).
    compare : str or None
        The controller kind of run B; None starts with the comparison off (run B then uses the
        default kind of :func:`fuzzyftc.controllers.controller_kinds` order, ``pid`` if present).
    """

    def __init__(self, raw: dict, compare: str | None = "pid"):
        kinds = controller_kinds()
        self.raw = copy.deepcopy(raw)
        self.raw_b = {"controller": {"kind": compare or ("pid" if "pid" in kinds else kinds[0])}}
        self.valid: dict[str, Scenario | None] = dict.fromkeys(RUNS)
        self.resolved: dict[str, dict | None] = dict.fromkeys(RUNS)
        self.problems: dict[str, list[str]] = {label: [] for label in RUNS}
        self.results: dict[str, Any] = dict.fromkeys(RUNS)
        self.shown: dict[str, Scenario | None] = dict.fromkeys(RUNS)  # the scenario each result is of
        self.controls: dict[tuple[str, str], FieldControl] = {}
        self.slots: dict[tuple[str, str], MessageSlot] = {}
        self._running: dict[str, RunControl] = {}
        self._results_in: dict[str, Any] = {}
        self.failures: dict[str, str] = {}  # runs that raised, by label
        self._generation = 0
        self._doc = pn.state.curdoc

        self.compare = pn.widgets.Checkbox(
            label="compare with a second controller (B)", value=compare is not None, css_classes=["explore-compare"]
        )
        self.compare.param.watch(lambda event: self._refresh(), "value")
        # the status and the metrics change at every run: bare markup models, whose text changes
        # cost the server nothing (a Panel pane's update walks the whole document's models,
        # ~0.1 s here) and the browser only new inner HTML (see LiveMarkup)
        self.status = LiveMarkup(
            css_classes=["explore-status"], sizing_mode="stretch_width", styles={"font-size": "13px"}
        )
        self.general = MessageSlot("A", "general", message_pane("general"), pn.Column(sizing_mode="stretch_width"))
        self.progress = pn.indicators.Progress(
            value=0, max=1000, width=220, visible=False, css_classes=["explore-progress"]
        )
        self.cancel = pn.widgets.Button(
            label="cancel the run", color="warning", disabled=True, width=140, css_classes=["explore-cancel"]
        )
        self.cancel.on_click(lambda event: self.cancel_runs())
        self._poll = pn.state.add_periodic_callback(self._show_progress, period=200, start=False)
        self._page: Any = None  # the tab's layout, once view() made it
        self.metrics = LiveMarkup(
            css_classes=["explore-metrics"],
            sizing_mode="stretch_width",
            styles={"font-size": "12px", "overflow-y": "auto", "max-height": "420px"},
            stylesheets=[METRICS_CSS],
        )
        self.export_run = pn.widgets.RadioButtonGroup(
            label="export run", options=list(RUNS), value="A", css_classes=["explore-export-run"]
        )
        self.export_run.param.watch(self._name_exports, "value")
        self.downloads = {
            what: pn.widgets.FileDownload(
                callback=partial(self._export, what),
                filename=f"scenario.{what}",
                label=label,
                embed=False,
                css_classes=[f"explore-export-{what}"],
                color="light",
                width=170,
            )
            for what, label in (
                ("toml", "scenario (TOML)"),
                ("csv", "trajectory (CSV)"),
                ("parquet", "trajectory (Parquet)"),
                ("png", "figure (PNG)"),
            )
        }

        self._validate()
        self.figure = EightPanels(get_plant(self.valid["A"].plant.name if self.valid["A"] else "two-pendulums"))
        self.plot = pn.pane.Bokeh(self.figure.layout, sizing_mode="fixed")
        self.legend = pn.pane.Bokeh(self.figure.legend, sizing_mode="fixed")  # the panels' legend, above them
        self.section_tabs = self._build_sections()
        self._route()
        pn.state.onload(self._refresh)
        pn.state.on_session_destroyed(self._end_session)

    # -- building the controls from the schema ----------------------------------------------------
    def _display_value(self, target: str, key: str, info) -> Any:
        raw = self._candidate(target)
        found, value = lookup(raw, key)
        if found:
            return value
        resolved = self.resolved[target]
        if resolved is not None and _same_kinds(raw, resolved, key):
            found, value = lookup(resolved, key)
            if found:
                return value
            if lookup(resolved, key.rpartition(".")[0])[0]:
                return None  # dumped without its none values
        return field_default(info)

    def _controls_of(self, target: str, prefix: str, model: type[BaseModel], names=None) -> list:
        layouts = []
        for name, info in model.model_fields.items():
            if names is not None and name not in names:
                continue
            key = f"{prefix}.{name}" if prefix else name
            choices = tuple(controller_kinds()) if key == "controller.kind" else None
            control = make_control(
                target, key, name, info, self._display_value(target, key, info), self._committed, self._typed, choices
            )
            self.controls[(target, key)] = control
            layouts.append(control.layout)
        return layouts

    def _slot(self, target: str, key: str):
        slot = MessageSlot(target, key, message_pane(key), pn.Column(sizing_mode="stretch_width", margin=0))
        self.slots[(target, key)] = slot
        return slot.holder

    def _forget(self, target: str, prefix: str) -> None:
        registry: dict[tuple[str, str], Any]
        for registry in (self.controls, self.slots):
            for entry in [k for k in registry if k[0] == target and (k[1] == prefix or k[1].startswith(prefix + "."))]:
                release_links(registry.pop(entry).holder)

    def _build_sections(self) -> list:
        """``(title, layout)`` of every section, in schema order after ``OPEN_SECTIONS``."""
        fields = Scenario.model_fields
        order = [n for n in OPEN_SECTIONS if n in fields] + [n for n in fields if n not in OPEN_SECTIONS]
        sections, scalars = [], []
        self._sections: dict[tuple[str, str], Any] = {}
        for name in order:
            annotation = fields[name].annotation
            if name == "controller":
                sections.append(self._section("A", "controller", "controller A"))
                sections.append(self._section("B", "controller", "controller B", header=[self.compare]))
            elif _is_model(annotation) or (get_origin(annotation) is list and _is_model(get_args(annotation)[0])):
                sections.append(self._section("A", name, name))
            else:
                scalars.append(name)
        self._scalar_names = scalars
        sections.append(self._section("A", "", "scenario"))
        return sections

    def _section(self, target: str, key: str, title: str, header=()):
        body = pn.Column(sizing_mode="stretch_width", margin=0)
        self._sections[(target, key)] = body
        self._fill_section(target, key)
        about = _about(key)
        items = [
            *header,
            pn.pane.Markdown(about, styles={"font-size": "12px", "color": "#555"}, margin=(0, 10)) if about else None,
            body,
        ]
        return title, pn.Column(
            *[item for item in items if item is not None],
            sizing_mode="stretch_width",
            css_classes=[f"explore-section-{target.lower()}-{key or 'scenario'}"],
            margin=0,
        )

    def _fill_section(self, target: str, key: str) -> None:
        """(Re)build the controls of one section from the schema and the current values."""
        body = self._sections[(target, key)]
        for prefix in [key] if key else self._scalar_names:
            self._forget(target, prefix)
        objects = [self._slot(target, key or "scenario")]
        if key == "":
            for name in self._scalar_names:
                objects += self._controls_of(target, "", Scenario, names=[name])
        elif key == "controller":
            kind = self._candidate(target).get("controller", {}).get("kind", DEFAULT_KIND)
            config = get_controller(kind if kind in controller_kinds() else DEFAULT_KIND).Config
            objects += self._controls_of(target, "controller", config)
        else:
            annotation = Scenario.model_fields[key].annotation
            if get_origin(annotation) is list:
                objects += self._list_items(key, get_args(annotation)[0])
            else:
                objects += self._controls_of(target, key, cast(type[BaseModel], annotation))  # a section
        body.objects = objects

    def _list_items(self, key: str, model: type[BaseModel]) -> list:
        items = self.raw.get(key) or []
        out = []
        for index, item in enumerate(items):
            kind = item.get("kind") if isinstance(item, dict) else None
            prefix = f"{key}.{index}"
            remove = pn.widgets.Button(
                label="remove", color="light", width=80, margin=(2, 10), css_classes=[f"explore-remove-{key}-{index}"]
            )
            remove.on_click(partial(self._remove_item, key, index))
            title = pn.pane.HTML(f"<b>{key}[{index}]</b>" + (f": {kind}" if kind else ""), margin=(6, 10, 0, 10))
            out.append(
                pn.Column(
                    title,
                    self._slot("A", prefix),
                    *self._controls_of("A", prefix, model, _item_fields(model, kind)),
                    remove,
                    sizing_mode="stretch_width",
                    margin=(4, 4),
                    styles={"border": "1px solid #ddd", "border-radius": "4px"},
                    css_classes=[f"explore-item-{key}-{index}"],
                )
            )
        add = pn.widgets.Button(
            label=f"add to {key}", color="light", margin=(4, 10), css_classes=[f"explore-add-{key}"]
        )
        add.on_click(partial(self._add_item, key))
        out.append(add)
        return out

    # -- edits -----------------------------------------------------------------------------------
    def _candidate(self, target: str) -> dict:
        """The mapping run ``target`` validates: B is A with B's controller section."""
        if target == "A":
            return self.raw
        return {**self.raw, "controller": self.raw_b.get("controller", {})}

    @_guarded
    def _committed(self, control: FieldControl, value: Any) -> None:
        target, key = control.target, control.key
        raw = self.raw if target == "A" else self.raw_b
        rebuild = None
        item_kind = re.fullmatch(r"(\w+)\.(\d+)\.kind", key)
        if key == "controller.kind":
            rebuild = "controller"
        elif item_kind:
            rebuild = item_kind.group(1)
            self._fresh_item(rebuild, int(item_kind.group(2)), value)
        try:
            apply_overrides(raw, {key: value}, LABEL)
        except ScenarioError as exc:
            control.set_message(str(exc).removeprefix(f"{LABEL}: "))
            return
        # on the server's next tick, once the browser's message is answered: the new data then
        # goes out at once (while a message is being handled its socket is locked, and Panel
        # retries writing what the handler changed every 10 ms); without a server, now
        pn.state.execute(partial(self._apply_edit, (target, rebuild) if rebuild else None), schedule=True)

    @_guarded
    def _apply_edit(self, rebuild: tuple[str, str] | None) -> None:
        self._refresh(rebuild=rebuild)

    def _fresh_item(self, key: str, index: int, kind: str) -> None:
        """A list entry of another kind keeps the fields the new kind takes, as a new controller
        section does (:func:`~fuzzyftc.scenarios.loader.apply_overrides`)."""
        model = get_args(Scenario.model_fields[key].annotation)[0]
        item = self.raw[key][index]
        keep = _item_fields(model, kind)
        self.raw[key][index] = {name: value for name, value in item.items() if name in keep}

    @_guarded
    def _typed(self, control: FieldControl, value: Any) -> None:
        """Check a text box as it is typed: the schema's messages for the scenario with it."""
        raw = copy.deepcopy(self._candidate(control.target))
        try:
            apply_overrides(raw, {control.key: value}, LABEL)
            problems = self._problems(raw)[1]
        except ScenarioError as exc:
            problems = [str(exc)]
        self._route((control.target, problems))

    @_guarded
    def _add_item(self, key: str, event=None) -> None:
        self.raw.setdefault(key, []).append(copy.deepcopy(NEW_ITEMS.get(key, {})))
        self._refresh(rebuild=("A", key))

    @_guarded
    def _remove_item(self, key: str, index: int, event=None) -> None:
        del self.raw[key][index]
        self._refresh(rebuild=("A", key))

    # -- validation and messages -----------------------------------------------------------------
    def _problems(self, raw: dict) -> tuple[Scenario | None, list[str]]:
        try:
            scenario = validate_scenario(copy.deepcopy(raw), LABEL)
        except ScenarioError as exc:
            return None, str(exc).splitlines()
        except Exception as exc:  # a validator that failed on an input it did not expect: still a message
            return None, [f"{LABEL}: {type(exc).__name__}: {exc}"]
        if scenario.sim.steps > MAX_STEPS:
            return None, [
                f"{LABEL}: sim.T = {scenario.sim.T:g}: sim.T / sim.dt = {scenario.sim.steps:,} steps; "
                f"the explorer runs at most {MAX_STEPS:,}"
            ]
        cost = estimated_cost(scenario)
        if cost > MAX_COST:
            return None, [_too_costly(scenario, cost)]
        return scenario, []

    def _validate(self) -> None:
        for label in RUNS:
            if label == "B" and not self.compare.value:
                self.valid["B"], self.problems["B"] = None, []
                continue
            scenario, self.problems[label] = self._problems(self._candidate(label))
            self.valid[label] = scenario
            if scenario is not None:
                self.resolved[label] = scenario_to_dict(scenario)

    def _route_target(self, target: str, lines: list[str]) -> list[str]:
        """Put each message beside the control or section whose key it names; returns the
        messages that concern ``target`` (B's sections other than its controller are A's)."""
        entries: list[tuple[tuple[str, str], MessageSlot | FieldControl]] = [
            *self.slots.items(),
            *self.controls.items(),
        ]
        registry = {key: item for (t, key), item in entries if t == target}
        placed: dict[str, list[str]] = defaultdict(list)
        concerned = []
        for line in lines:
            text = line.removeprefix(f"{LABEL}: ")
            key = message_key(text)
            if target == "B" and not key.startswith("controller"):
                continue
            concerned.append(text)
            matches = [k for k in registry if key == k or key.startswith(k + ".")]
            if matches:
                placed[max(matches, key=len)].append(text)
        for key, item in registry.items():
            item.set_message("\n".join(placed.get(key, [])))
        return concerned

    def _route(self, typed: tuple[str, list[str]] | None = None) -> None:
        """Place every run's messages, and list them all above the plots (a section's tab may be
        closed); ``typed``: ``(target, messages)`` of a text box being typed in."""
        summary = []
        for label in RUNS:
            lines = typed[1] if typed is not None and typed[0] == label else self.problems[label]
            if typed is None or typed[0] == label:
                lines = self._route_target(label, lines)
            else:
                lines = [line.removeprefix(f"{LABEL}: ") for line in lines]
            summary += [
                f"{label}: {line}" for line in lines if label == "A" or message_key(line).startswith("controller")
            ]
        self.general.set_message("\n".join(summary))

    def _sync(self) -> None:
        """Show the resolved value of every key the user has not set (a default that depends on
        another key, such as the fault time that splits the metrics' windows)."""
        for (target, key), control in self.controls.items():
            resolved = self.resolved[target]
            if self.valid[target] is None or lookup(self._candidate(target), key)[0]:
                continue
            if _same_kinds(self._candidate(target), resolved, key):
                control.show(lookup(resolved, key)[1])

    def _refresh(self, rebuild: tuple[str, str] | None = None) -> None:
        """After an edit: validate, rebuild what changed shape, place the messages, run."""
        with pn.io.hold(self._doc):
            self._refresh_held(rebuild)

    def _refresh_held(self, rebuild: tuple[str, str] | None) -> None:
        self._validate()
        if rebuild is not None:
            self._fill_section(*rebuild)
        self._route()
        self._sync()
        scenario = self.valid["A"]
        if scenario is not None and scenario.plant.name != self.figure.plant.name:
            self.figure = EightPanels(get_plant(scenario.plant.name))
            self.plot.object = self.figure.layout
            self.legend.object = self.figure.legend
            self.shown = dict.fromkeys(RUNS)
        self.figure.show_compare(self.compare.value)
        if not self.compare.value:
            self.export_run.value = "A"
        self.export_run.options = list(RUNS) if self.compare.value else ["A"]
        stale = [label for label in RUNS if self.valid[label] is not None and self.valid[label] != self.shown[label]]
        if not self.compare.value and self.results["B"] is not None:
            self.results["B"], self.shown["B"] = None, None
            self.figure.show_run("B", None)
            self.figure.fit_ranges()
            self._show_metrics()
        if stale:
            self._start(stale)
        else:
            self._show_status()

    # -- runs ------------------------------------------------------------------------------------
    def _valid(self, label: str) -> Scenario:
        scenario = self.valid[label]
        if scenario is None:  # the callers run only the tabs whose scenario validated
            raise RuntimeError(f"run {label} has no valid scenario")
        return scenario

    def _start(self, labels: list[str]) -> None:
        """Start runs ``labels`` on worker threads; their results are drawn on the server's loop
        (without a server, before this returns)."""
        self._generation += 1
        generation = self._generation
        self.cancel_runs()
        controls = {label: RunControl() for label in labels}
        self._running = controls
        results: dict[str, Any] = {}
        self._results_in = results  # runs of this generation that have finished
        remaining = [len(labels)]
        lock = threading.Lock()

        def finished(label, future):
            try:
                results[label] = future.result()
            except Exception as exc:  # a run that failed is reported, and the tab goes on
                results[label] = exc
            with lock:
                remaining[0] -= 1
                last = remaining[0] == 0
            if last and self._doc is not None:
                try:
                    self._doc.add_next_tick_callback(partial(self._finished, generation, results))
                except Exception:  # the tab was closed meanwhile
                    pass

        futures: list[Future] = []
        long_runs = False
        for label in labels:
            scenario = self._valid(label)
            lane = "quick" if estimated_cost(scenario) <= QUICK_COST else "long"
            long_runs = long_runs or lane == "long"
            futures.append(_workers(lane).submit(run_scenario, scenario, controls[label]))
            futures[-1].add_done_callback(partial(finished, label))
        if self._doc is None:  # no server (the Python API, the tests): no loop to hand the results to
            for future in futures:
                future.exception()  # waits; what it raised is in `results`
            self._complete(generation, results)
        elif long_runs and not self._poll.running:
            self._poll.start()

    def cancel_runs(self) -> None:
        """Stop the runs in flight at their next look (their samples so far are drawn)."""
        for control in self._running.values():
            control.cancel()

    def _end_session(self, session_context) -> None:
        """The tab's session ended: stop its runs and release what outlives its objects.

        Panel keeps every widget's JavaScript links (``panel.links.Callback.registry``, a weak
        mapping whose entries refer back to the widget; ``EditableFloatSlider`` makes one), so
        without this every tab's controls, plots and results stayed in memory for good.
        """
        self.cancel_runs()
        self._running = {}
        if self._poll.running:
            self._poll.stop()
        if self._page is not None:
            release_links(self._page)

    def _show_progress(self) -> None:
        if not self._running:
            return
        done = self._results_in
        fraction = sum(1.0 if label in done else c.progress for label, c in self._running.items()) / len(self._running)
        # shown only for a run still going at the first look: a short run changes nothing on the page
        self.progress.visible = True
        self.cancel.disabled = False
        self.progress.value = int(1000 * fraction)
        self.status.text = f"running {', '.join(self._running)}: {100 * fraction:.0f} %"

    def _finished(self, generation: int, results: dict[str, Any]) -> None:
        """Runs on worker threads are done (called on the server's loop)."""
        with pn.io.hold(self._doc):  # one message to the browser for all of it
            self._complete(generation, results)

    def _complete(self, generation: int, results: dict[str, Any]) -> None:
        if generation != self._generation:
            return  # superseded by a later edit
        self._running = {}
        if self._poll.running:
            self._poll.stop()
        self.progress.visible = False
        self.cancel.disabled = True  # (unchanged values send nothing to the browser)
        try:
            self._draw(results)
        except Exception as exc:  # whatever went wrong drawing, the tab stays usable and says so
            self.status.text = f"drawing the results failed: {type(exc).__name__}: {exc}"

    def _draw(self, results: dict[str, Any]) -> None:
        for label, result in results.items():
            if isinstance(result, Exception):
                self.results[label], self.shown[label] = None, None
                self.failures[label] = f"{type(result).__name__}: {result}"
                self.figure.show_run(label, None)
                continue
            self.failures.pop(label, None)
            self.results[label], self.shown[label] = result, result.scenario
            self.figure.show_run(label, result)
            if label == "A":
                self.figure.show_reference(result)
                self.figure.show_settings(result.scenario)
        self.figure.fit_ranges()
        self._show_metrics()
        self._show_status()
        self._name_exports()

    def _name_exports(self, event=None) -> None:
        label = self.export_run.value
        result = self.results.get(label)
        name = result.scenario.name if result is not None else "scenario"
        suffix = {"csv": "-trajectory.csv", "parquet": "-trajectory.parquet", "png": ".png", "toml": ".toml"}
        for what, download in self.downloads.items():
            download.filename = f"{name}-{label}{suffix[what]}"

    def _show_metrics(self) -> None:
        """The table of :func:`fuzzyftc.metrics_frame`: one row per metric, one column per run."""
        runs = {f"{label}: {r.scenario.controller.kind}": r for label, r in self.results.items() if r is not None}
        if not runs:
            self.metrics.text = ""
            return
        records = [metrics_row(result) for result in runs.values()]  # metrics_frame's rows, without pandas
        keys = [key for key in dict.fromkeys(key for record in records for key in record) if key != "scenario"]
        head = "".join(f"<th>{html.escape(name)}</th>" for name in runs)
        body = "".join(
            f"<tr><th>{html.escape(key)}</th>"
            + "".join(f"<td>{_format_metric(row.get(key))}</td>" for row in records)  # none: another kind's
            + "</tr>"
            for key in keys
        )
        outcomes = "".join(f"<td>{r.outcome}</td>" for r in runs.values())
        self.metrics.text = (
            f"<table><thead><tr><th></th>{head}</tr></thead>"
            f"<tbody>{body}<tr><th>outcome</th>{outcomes}</tr></tbody></table>"
        )

    def _show_status(self) -> None:
        parts = []
        for label in RUNS:
            if label == "B" and not self.compare.value:
                continue
            result = self.results[label]
            if label in self.failures:
                parts.append(f"<b>{label}</b>: the run failed: {html.escape(self.failures[label])}")
            elif self.problems[label]:
                parts.append(
                    f"<b>{label}</b>: the scenario as edited is invalid ({len(self.problems[label])} "
                    "problem(s), shown beside their keys); the plots show the last valid one"
                )
            elif result is not None:
                outcome = result.outcome
                if outcome == "cancelled":
                    outcome = f"cancelled at t = {result.t[-1] if result.t.size else 0.0:g} s"
                elif outcome == "diverged":
                    outcome = f"diverged at t = {result.diverged_at:g} s"
                kept = f", every {result.log_every}th sample kept" if result.log_every > 1 else ""
                parts.append(f"<b>{label}</b> ({result.scenario.controller.kind}): {outcome}{kept}")
        self.status.text = "; ".join(parts)

    # -- exports ---------------------------------------------------------------------------------
    def _export(self, what: str):
        label = self.export_run.value
        result = self.results[label]
        if result is None:
            return io.StringIO("")
        if what == "toml":
            return io.StringIO(dump_scenario(result.scenario))
        if what == "csv":
            return io.StringIO(result.to_pandas().to_csv(index=False))
        buffer = io.BytesIO()
        if what == "parquet":
            result.to_pandas().to_parquet(buffer, index=False)
        else:
            import matplotlib.pyplot as plt

            figure = result.plot()
            figure.savefig(buffer, format="png", dpi=110)
            plt.close(figure)
        buffer.seek(0)
        return buffer

    # -- the page ----------------------------------------------------------------------------------
    def view(self):
        """The tab's page: the sections on the left, status, plots, metrics and exports on the right."""
        # a tab per section, rendered when opened: the browser then lays out one section, not all
        sidebar = pn.Tabs(
            *self.section_tabs,
            dynamic=True,
            tabs_location="left",
            width=500,
            styles={"overflow-y": "auto", "max-height": "calc(100vh - 16px)"},
            css_classes=["explore-sidebar"],
        )
        header = pn.Row(
            pn.pane.Markdown("### fuzzyftc explore", margin=(0, 10)),
            self.progress,
            self.cancel,
            sizing_mode="stretch_width",
        )
        exports = pn.Row(
            pn.pane.Markdown("export run", margin=(8, 6)),
            self.export_run,
            *self.downloads.values(),
            sizing_mode="stretch_width",
        )
        main = pn.Column(
            header,
            pn.pane.Bokeh(self.status.model, sizing_mode="stretch_width"),
            self.general.holder,
            self.legend,
            self.plot,
            pn.Card(
                pn.pane.Bokeh(self.metrics.model, sizing_mode="stretch_width"),
                title="metrics (SPEC 4; see fuzzyftc.metrics)",
                sizing_mode="stretch_width",
                css_classes=["explore-metrics-card"],
            ),
            exports,
            sizing_mode="stretch_width",
        )
        self._page = pn.Row(sidebar, main, sizing_mode="stretch_width")
        return self._page


def _too_costly(scenario: Scenario, cost: int) -> str:
    """The message refusing a run whose cost is above ``MAX_COST``, naming what it is made of."""
    parts, remedies = [f"{scenario.sim.steps:,} steps"], ["shorten sim.T", "lengthen sim.dt"]
    if get_controller(scenario.controller.kind).uses_fuzzy:
        parts.append(f"{get_plant(scenario.plant.name).q * scenario.fuzzy.rules:,} fuzzy rules (fuzzy.centers)")
        remedies.append("use fewer fuzzy sets")
    if scenario.sim.mode == "sampled":
        parts.append(f"sim.substeps = {scenario.sim.substeps}")
        remedies.append("fewer substeps")
    return (
        f"{LABEL}: sim.T = {scenario.sim.T:g}: {', '.join(parts)}: about {cost:.2g} rule evaluations; "
        f"the explorer runs at most {MAX_COST:.2g} per run (10 to 30 s): {', '.join(remedies[:-1])} "
        f"or {remedies[-1]}"
    )


def _is_model(annotation) -> bool:
    return isinstance(annotation, type) and issubclass(annotation, BaseModel)


def _item_fields(model: type[BaseModel], kind: str | None) -> list[str]:
    """The fields of a list entry of ``kind``: all, less those that belong to other kinds only."""
    table = KIND_FIELDS.get(model)
    if table is None or kind not in table:
        return list(model.model_fields)
    specific = set().union(*(allowed for allowed, _ in table.values()))
    return [name for name in model.model_fields if name not in specific or name in table[kind][0]]


def _about(key: str) -> str:
    """The first sentence of a section's docstring (what the schema says the section is)."""
    if key == "controller":
        return "the controller kind; its parameters follow its Config (fuzzyftc controllers)"
    info = Scenario.model_fields.get(key)
    if info is None:
        return ""
    annotation = get_args(info.annotation)[0] if get_origin(info.annotation) is list else info.annotation
    doc = (annotation.__doc__ or "").strip().split("\n\n")[0]
    doc = re.sub(r":\w+:`([^`]*)`", r"\1", doc)  # reST roles (:mod:`...`) as plain names
    return " ".join(doc.replace("``", "").split())

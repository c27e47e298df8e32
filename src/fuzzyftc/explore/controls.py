"""Controls generated from the scenario schema: one widget per field of a section, chosen by its type.

Nothing here lists scenario keys. A field's widget follows from its pydantic annotation and its
current value (:func:`field_kind`):

==============================================  ==========================================
annotation                                      widget
==============================================  ==========================================
``Literal[...]``                                a select of the choices
``float`` (``Real``, ``Positive``, ...)          a slider with an editable box; it starts at
                                                0 for ``Positive`` / ``NonNegative``
``int``                                         an integer box (bounds from ``ge`` / ``le``)
``str``                                         a text box
``NumberOrExpression``                          a text box: a number, or an expression of
                                                ``t``, the states and the inputs
anything else (lists, tables, ``... | None``     a text box holding a TOML value, read as
with no value)                                  ``fuzzyftc run --set KEY=VALUE`` reads it
==============================================  ==========================================

The label is the field's name, its tooltip the field's ``description``. A control reports a
*committed* value (slider released, Enter or leaving a box) and, for text boxes, every keystroke
(so an expression is checked as it is typed); the explorer validates both through the scenario
schema and shows the schema's message beside the control.
"""

from __future__ import annotations

import html
import math
import re
import types
from collections.abc import Callable
from dataclasses import dataclass, field
from typing import Annotated, Any, ClassVar, Literal, Union, get_args, get_origin

import panel as pn
import tomli_w
from annotated_types import Ge, Le
from pydantic.fields import FieldInfo
from pydantic_core import PydanticUndefined

from ..config_types import non_negative, number_or_expression, positive, real
from ..scenarios.loader import parse_overrides

Kind = Literal["choice", "number", "integer", "text", "expression", "toml"]

MESSAGE_STYLE = {"color": "#b00020", "font-size": "12px", "white-space": "pre-wrap"}


class _ReleaseSlider(pn.widgets.FloatSlider):
    # Panel holds a widget's incoming changes for 50 ms to collect bursts; a slider's release is one
    # event, and those 50 ms are a third of the explorer's budget from release to redrawn plots
    # ('value' too: a pending 'value' change holds the 'value_throttled' behind it)
    _priority_changes: ClassVar[list[str]] = ["value", "value_throttled"]


class NumberSlider(pn.widgets.EditableFloatSlider):
    """A slider with an editable box whose release reaches the server at once."""

    _slider_widget = _ReleaseSlider


def release_links(layout: Any) -> None:
    """Unregister the JavaScript links and callbacks of every object in ``layout``.

    Panel records them in ``panel.links.Callback.registry``, a weak mapping from each source
    widget to its links; a link refers back to its widget (``EditableFloatSlider``'s box links to
    its slider), so the entry, the widget and everything it reaches would stay alive after the
    widget left the page. Called for controls that are replaced and for a tab whose session ended.
    """
    from panel.links import Callback, Link

    for part in layout.select():
        for link in list(Callback.registry.get(part, ())):
            if isinstance(link, Link):
                link.unlink()
            else:
                link.unwatch()


def _unwrap(annotation: Any, metadata: list) -> tuple[Any, list, bool]:
    """``(base annotation, validators and constraints, optional)`` of a field's annotation."""
    optional = False
    if get_origin(annotation) in (Union, types.UnionType):
        rest = [a for a in get_args(annotation) if a is not type(None)]
        if len(rest) == 1 and len(rest) < len(get_args(annotation)):
            annotation, optional = rest[0], True
    if get_origin(annotation) is Annotated:
        annotation, *extra = get_args(annotation)
        metadata = [*metadata, *extra]
    return annotation, list(metadata), optional


def _validators(metadata: list) -> set:
    return {getattr(m, "func", None) for m in metadata}


def choices_of(annotation: Any) -> tuple | None:
    """The choices of a ``Literal`` (also inside ``Literal[...] | list[Literal[...]]``), else None."""
    if get_origin(annotation) is Literal:
        return get_args(annotation)
    if get_origin(annotation) in (Union, types.UnionType):
        for arg in get_args(annotation):
            if get_origin(arg) is Literal:
                return get_args(arg)
    return None


def field_kind(info: FieldInfo, value: Any) -> Kind:
    """Which widget edits a field with this annotation holding ``value`` (see the module docstring)."""
    annotation, metadata, _ = _unwrap(info.annotation, info.metadata)
    choices = choices_of(annotation)
    if choices is not None:
        return "choice" if value in choices else "toml"
    if number_or_expression in _validators(metadata):
        return "expression"
    if annotation is float and real in _validators(metadata):
        return "number" if isinstance(value, (int, float)) and not isinstance(value, bool) else "toml"
    if annotation is int:
        return "integer" if isinstance(value, int) and not isinstance(value, bool) else "toml"
    if annotation is str:
        return "text"
    return "toml"


def toml_text(value: Any) -> str:
    """``value`` as the TOML value that :func:`parse_overrides` reads back ("" for none), inline."""
    if value is None:
        return ""
    if isinstance(value, dict):
        items = (
            f"{k if re.fullmatch(r'[A-Za-z0-9_-]+', k) else tomli_w.dumps({'k': k})[4:].strip()} = {toml_text(v)}"
            for k, v in value.items()
        )
        return "{" + ", ".join(items) + "}"
    if isinstance(value, (list, tuple)):
        return "[" + ", ".join(toml_text(v) for v in value) + "]"
    return tomli_w.dumps({"v": value})[4:].strip()


def read_text(kind: Kind, text: str) -> Any:
    """A text box's content as the value it means (``""``: none)."""
    if kind == "text":
        return text
    if not text.strip():
        return None
    return parse_overrides([f"v={text}"])["v"]


def slider_bounds(value: float, metadata: list) -> tuple[float, float, float]:
    """``(start, end, step)`` around ``value``: up to twice its size, from 0 for a value that
    cannot be negative; about 200 steps of a round size."""
    validators = _validators(metadata)
    size = 2.0 * abs(value) if value else 1.0
    step = 10.0 ** math.floor(math.log10(size / 200.0))
    start = 0.0 if validators & {positive, non_negative} else -size
    if positive in validators:
        start = step
    return start, max(size, start + step), step


def _round(value: float) -> float:
    # a slider's position is start + k step in binary floating point (4.199999999999999);
    # 12 significant digits keep every typed value and give the scenario 4.2
    return float(f"{value:.12g}")


@dataclass(eq=False)
class MessageSlot:
    """Where the messages for a key go: beside a section or a list item (``faults.0``).

    The message pane joins ``holder`` only while it has something to say: the page then holds
    no hidden panes (each costs the browser's style and layout work at every redraw).
    """

    target: str
    key: str
    message: Any
    holder: Any

    def set_message(self, text: str) -> None:
        show_message(self.message, self.holder, text)


def show_message(message: Any, holder: Any, text: str) -> None:
    """Put ``text`` in the ``message`` pane, which joins ``holder`` only while it is not empty."""
    text = html.escape(text, quote=False)  # an expression may hold < or &
    if text == message.object:
        return
    message.object = text
    shown = any(item is message for item in holder.objects)
    if text and not shown:
        holder.append(message)
    elif not text and shown:
        holder.remove(message)


@dataclass(eq=False)
class FieldControl:
    """One field's widget and the message beside it.

    Attributes
    ----------
    target : str
        Which scenario it edits ("A", or "B" for the second controller).
    key : str
        The dotted key, as ``fuzzyftc run --set`` takes it (``faults.0.value``).
    kind : str
        See :func:`field_kind`.
    widget : panel widget
    message : panel pane
        The schema's message for this key, empty when it is valid.
    """

    target: str
    key: str
    kind: Kind
    widget: Any
    message: Any
    holder: Any
    _quiet: bool = field(default=False, repr=False)

    @property
    def layout(self):
        return self.holder

    def set_message(self, text: str) -> None:
        show_message(self.message, self.holder, text)

    def show(self, value: Any) -> None:
        """Display ``value`` without reporting it as an edit."""
        if self.kind in ("number", "integer") and (isinstance(value, bool) or not isinstance(value, (int, float))):
            return  # a number control cannot show "none"; it keeps its last number
        if self.kind == "choice" and value not in self.widget.options:
            return
        if self.kind not in ("number", "integer", "choice"):
            text = value if self.kind == "text" else toml_text(value)
            value = value if self.kind == "expression" and isinstance(value, str) else text
        if self.widget.value == value and getattr(self.widget, "value_input", value) == value:
            return  # shown already (the explorer shows every resolved default after each edit)
        self._quiet = True
        try:
            self.widget.value = value
            if self.kind not in ("number", "integer", "choice"):
                self.widget.value_input = value
        finally:
            self._quiet = False


def message_pane(key: str) -> Any:
    """The pane of the messages for ``key``."""
    css = "explore-message-" + key.replace(".", "-")
    return pn.pane.HTML(
        "",
        styles=MESSAGE_STYLE,
        css_classes=["explore-message", css],
        margin=(0, 10, 4, 10),
        sizing_mode="stretch_width",
    )


def make_control(
    target: str,
    key: str,
    name: str,
    info: FieldInfo,
    value: Any,
    on_commit: Callable[[FieldControl, Any], None],
    on_typing: Callable[[FieldControl, Any], None],
    choices: tuple | None = None,
) -> FieldControl:
    """The control of field ``name`` (``info``) at dotted ``key``, showing ``value``.

    ``on_commit(control, value)`` is called with a committed value, ``on_typing(control, value)``
    with the value a text box holds after each keystroke. ``choices`` overrides the annotation's
    (controller kinds are a registry, not a ``Literal``).
    """
    kind: Kind = "choice" if choices is not None else field_kind(info, value)
    annotation, metadata, optional = _unwrap(info.annotation, info.metadata)
    description = info.description or None
    css = ["explore-control", f"explore-{target.lower()}-" + key.replace(".", "-")]
    common = {
        "label": name,
        "description": description,
        "css_classes": css,
        "sizing_mode": "stretch_width",
        "margin": (4, 10, 0, 10),
    }
    if kind == "choice":
        options = list(choices if choices is not None else choices_of(annotation) or ())
        widget = pn.widgets.Select(options=options, value=value, **common)
    elif kind == "number":
        start, end, step = slider_bounds(float(value), metadata)
        del common["description"]  # sliders have no tooltip of their own: a tooltip icon beside them
        widget = NumberSlider(start=start, end=end, step=step, value=float(value), **common)
    elif kind == "integer":
        bounds: dict[str, Any] = {}
        for constraint in metadata:
            if isinstance(constraint, Ge):
                bounds["start"] = constraint.ge
            elif isinstance(constraint, Le):
                bounds["end"] = constraint.le
        widget = pn.widgets.IntInput(value=value, **bounds, **common)
    else:
        text = value if kind == "text" or (kind == "expression" and isinstance(value, str)) else toml_text(value)
        placeholder = "none" if optional else ("a number or an expression" if kind == "expression" else "")
        widget = pn.widgets.TextInput(value=text or "", placeholder=placeholder, **common)
    message = message_pane(key)
    shown = widget
    if kind == "number" and description:
        shown = pn.Row(
            widget,
            pn.widgets.TooltipIcon(value=description, margin=(20, 4, 0, 0)),
            sizing_mode="stretch_width",
            margin=0,
        )
    control = FieldControl(target, key, kind, widget, message, pn.Column(shown, sizing_mode="stretch_width", margin=0))

    def committed(event):
        if control._quiet:
            return
        value = event.new
        if kind == "number":
            value = _round(value)
            if value != event.new:
                control.show(value)
        elif kind not in ("choice", "integer"):
            value = read_text(kind, value)
        on_commit(control, value)

    def typed(event):
        if not control._quiet:
            on_typing(control, read_text(kind, event.new))

    widget.param.watch(committed, "value_throttled" if kind == "number" else "value")
    if isinstance(widget, pn.widgets.TextInput):
        widget.param.watch(typed, "value_input")
    return control


def field_default(info: FieldInfo) -> Any:
    """The field's default (None for a required field)."""
    default = info.get_default(call_default_factory=True)
    return None if default is PydanticUndefined else default

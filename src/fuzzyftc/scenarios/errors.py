"""Errors of what a user gives, in one line each: :class:`ScenarioError` and the messages that
name the key, the value and what is allowed, for scenarios and for the other files' models."""

from __future__ import annotations

import re
from collections.abc import Mapping

from pydantic import BaseModel, ValidationError

from ..controllers import DEFAULT_KIND, get_controller


class ScenarioError(ValueError):
    """A scenario that cannot be loaded or run: the message names the file, the key, the value and
    what is allowed, in one line per problem."""


def exception_line(exc: BaseException) -> str:
    """``"Type: the first line of its message"``: what a library's exception says, in one line
    (SQLAlchemy's go on with the statement and a link, some of Dask's with a traceback)."""
    text = str(exc).strip()
    return f"{type(exc).__name__}: {text.splitlines()[0]}" if text else type(exc).__name__


def _format_location(loc: tuple) -> str:
    out = ""
    for part in loc:
        out += f"[{part}]" if isinstance(part, int) else (f".{part}" if out else str(part))
    return out


def _clip_value(value) -> str:
    """The repr of a bad value, short: a 400-digit number or a long string must not fill the line."""
    text = repr(value)
    return text if len(text) <= 80 else text[:60] + f"... ({len(text):,} characters)"


_LONG_NUMBER = re.compile(r"\d{40,}")


def _has(node, part) -> bool:
    if isinstance(node, Mapping):
        return part in node
    return isinstance(part, int) and 0 <= part < len(node)


def _section_model(model: type[BaseModel], part, raw, root: type[BaseModel]) -> type[BaseModel] | None:
    """The model of field ``part`` of ``model`` (the named kind's section for ``controller``)."""
    if model is root and part == "controller":
        kind = raw.get("kind", DEFAULT_KIND) if isinstance(raw, Mapping) else DEFAULT_KIND
        try:
            return get_controller(kind).Config
        except (KeyError, TypeError):
            return None
    field = model.model_fields.get(part)
    if field is None:
        return None
    annotation = field.annotation
    args = getattr(annotation, "__args__", ()) or (annotation,)
    for arg in args:  # list[Section] and Section | None
        for candidate in getattr(arg, "__args__", ()) or (arg,):
            if isinstance(candidate, type) and issubclass(candidate, BaseModel):
                return candidate
    return None


def _allowed_keys(loc: tuple, raw, root: type[BaseModel]) -> tuple[list[str], str]:
    """Field names of the section at ``loc`` and what names it (for 'unknown key' messages)."""
    model: type[BaseModel] = root
    node = raw
    what = ""
    for part in loc[:-1]:
        node = node[part] if isinstance(node, (Mapping, list)) and _has(node, part) else None
        if isinstance(part, int):
            continue
        if model is root and part == "controller":
            kind = node.get("kind", DEFAULT_KIND) if isinstance(node, Mapping) else DEFAULT_KIND
            what = f" of controller kind {kind!r}"
        section = _section_model(model, part, node, root)
        if section is None:
            return [], ""
        model = section
    return list(model.model_fields), what


def format_validation_error(label: str, exc: ValidationError, raw, root: type[BaseModel]) -> str:
    """One line per problem, naming the key, the bad value and what is allowed."""
    lines = format_validation_lines(label, exc, raw, root)
    return "\n".join(_LONG_NUMBER.sub(lambda m: f"<a {len(m.group())}-digit number>", line) for line in lines)


def format_validation_lines(label: str, exc: ValidationError, raw, root: type[BaseModel]) -> list[str]:
    lines = []
    for err in exc.errors(include_url=False):
        loc = tuple(err["loc"])
        where = _format_location(loc)
        msg = err["msg"].removeprefix("Value error, ")
        if err["type"] == "extra_forbidden":
            allowed, what = _allowed_keys(loc, raw or {}, root)
            lines.append(
                f"{label}: unknown key {where!r}{what}" + (f"; allowed here: {', '.join(allowed)}" if allowed else "")
            )
        elif not loc or isinstance(err.get("input"), dict):
            lines.append(f"{label}: {(where + ': ') if where else ''}{msg}")
        else:
            lines.append(f"{label}: {where} = {_clip_value(err.get('input'))}: {msg}")
    return lines


# -- errors naming the key, for the other files' models -------------------------------------------
def _field_model(model: type[BaseModel] | None, part) -> type[BaseModel] | None:
    """The model of field ``part`` of ``model`` (through ``list[...]`` and ``... | None``)."""
    if model is None or isinstance(part, int):
        return model
    field = model.model_fields.get(part)
    if field is None:
        return None
    stack = [field.annotation]
    while stack:
        annotation = stack.pop()
        if isinstance(annotation, type) and issubclass(annotation, BaseModel):
            return annotation
        stack.extend(getattr(annotation, "__args__", ()))
    return None


def format_validation_errors(label: str, exc: ValidationError, root: type[BaseModel]) -> str:
    """One line per problem of validating ``root`` (a campaign, tuning or study file), naming the
    key, the value and what is allowed."""
    lines = []
    for err in exc.errors(include_url=False):
        loc = tuple(err["loc"])
        where = _format_location(loc)
        msg = err["msg"].removeprefix("Value error, ")
        if err["type"] == "extra_forbidden":
            model: type[BaseModel] | None = root
            for part in loc[:-1]:
                model = _field_model(model, part)
            allowed = f"; allowed here: {', '.join(model.model_fields)}" if model else ""
            lines.append(f"{label}: unknown key {where!r}{allowed}")
        elif err["type"] == "missing":
            lines.append(f"{label}: {where}: required key missing")
        elif not loc or isinstance(err.get("input"), dict):
            lines.append(f"{label}: {(where + ': ') if where else ''}{msg}")
        else:
            lines.append(f"{label}: {where} = {_clip_value(err.get('input'))}: {msg}")
    return "\n".join(lines)

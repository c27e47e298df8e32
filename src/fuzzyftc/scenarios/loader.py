"""Scenario files: presets, TOML loading, dotted overrides and the resolved dump.

This is the boundary: every problem with what a user gives (a file that is not there, not text,
not TOML; an override that does not parse; a key or value the schema refuses; a run too large to
allocate) becomes a :class:`ScenarioError`, a ``ValueError`` whose message says in one line which
key, which value and what is allowed. Nothing past it raises on input.
"""

from __future__ import annotations

import re
import tomllib
from collections.abc import Iterable, Mapping
from importlib import resources
from pathlib import Path
from typing import Any

import tomli_w
from pydantic import BaseModel, ValidationError

from ..controllers import DEFAULT_KIND, get_controller
from .model import Scenario

MAX_FILE_BYTES = 4 * 1024 * 1024  # a scenario file is a few kB; a campaign file a few hundred
MAX_NESTING = 32  # tables and arrays inside each other; the schema's deepest is 3
_KEY_PART = re.compile(r"[A-Za-z_][A-Za-z0-9_]*\Z|[0-9]+\Z")


class ScenarioError(ValueError):
    """A scenario that cannot be loaded or run: the message names the file, the key, the value and
    what is allowed, in one line per problem."""


def exception_line(exc: BaseException) -> str:
    """``"Type: the first line of its message"``: what a library's exception says, in one line
    (SQLAlchemy's go on with the statement and a link, some of Dask's with a traceback)."""
    text = str(exc).strip()
    return f"{type(exc).__name__}: {text.splitlines()[0]}" if text else type(exc).__name__


def preset_names() -> list[str]:
    """Names of the scenarios shipped with fuzzyftc (``paper-case1`` ...)."""
    folder = resources.files("fuzzyftc.scenarios") / "presets"
    return sorted(p.name[:-5] for p in folder.iterdir() if p.name.endswith(".toml"))


def _read_source(name_or_path: str | Path) -> tuple[str, str]:
    """``(label, text)`` of a preset name or a file path."""
    if not isinstance(name_or_path, (str, Path)):
        raise ScenarioError(
            f"expected a preset name or a file path, got {type(name_or_path).__name__} "
            f"{name_or_path!r}; presets: {', '.join(preset_names())}"
        )
    name = str(name_or_path)
    if name in preset_names():
        text = (resources.files("fuzzyftc.scenarios") / "presets" / f"{name}.toml").read_text("utf-8")
        return name, text
    return name, read_text_file(Path(name), "scenario")


def read_text_file(path: Path, what: str = "file") -> str:
    """The UTF-8 text of ``path``, or a one-line :class:`ScenarioError` saying why not."""
    try:
        if not path.exists():
            hint = f"; presets: {', '.join(preset_names())}" if what == "scenario" else ""
            raise ScenarioError(f"{str(path)!r}: no such preset or file{hint}")
        if not path.is_file():
            raise ScenarioError(f"{path}: not a file")
        size = path.stat().st_size
        if size > MAX_FILE_BYTES:
            raise ScenarioError(f"{path}: {size:,} bytes; a {what} file is at most {MAX_FILE_BYTES:,} bytes")
        data = path.read_bytes()
    except OSError as exc:
        raise ScenarioError(f"{path}: cannot be read ({exc.strerror or exc})") from None
    try:
        return data.decode("utf-8")
    except UnicodeDecodeError as exc:
        raise ScenarioError(
            f"{path}: not UTF-8 text (byte 0x{data[exc.start]:02x} at position {exc.start}); "
            f"a {what} file is TOML in UTF-8"
        ) from None


def parse_toml(text: str, label: str) -> dict:
    """Parse TOML text, refusing syntax errors and absurd nesting in one line."""
    try:
        raw = tomllib.loads(text)
    except tomllib.TOMLDecodeError as exc:
        raise ScenarioError(f"{label}: TOML syntax error: {exc}") from None
    except RecursionError:
        raise ScenarioError(f"{label}: arrays or tables nested too deeply (at most {MAX_NESTING})") from None
    check_nesting(raw, label)
    return raw


def check_nesting(value, label: str, depth: int = 0, where: str = "") -> None:
    """Refuse values nested deeper than ``MAX_NESTING`` (no key of the schema needs more than 3)."""
    if depth > MAX_NESTING:
        raise ScenarioError(f"{label}: {where or 'the file'} is nested more than {MAX_NESTING} deep")
    if isinstance(value, dict):
        for key, item in value.items():
            check_nesting(item, label, depth + 1, f"{where}.{key}" if where else str(key))
    elif isinstance(value, (list, tuple)):
        for item in value:
            check_nesting(item, label, depth + 1, where)


def parse_overrides(items: Iterable[str] | Mapping[str, Any] | None) -> dict[str, Any]:
    """``["sim.T=10", "controller.robust_term=tanh"]`` -> ``{"sim.T": 10.0, ...}``.

    A value is read as a TOML value (``10``, ``1.5``, ``"sat"``, ``[2.0, 3.0]``, ``true``); a bare
    word that is not valid TOML is taken as a string, so ``sim.mode=sampled`` works unquoted.
    """
    if items is None:
        return {}
    if isinstance(items, Mapping):
        out = {}
        for key, value in items.items():
            _check_key(key, key)
            check_nesting(value, f"override {key}")
            out[key] = value
        return out
    if isinstance(items, (str, bytes)) or not isinstance(items, Iterable):
        raise ScenarioError(f"overrides: expected a mapping or a list of 'KEY=VALUE' strings, got {items!r}")
    out = {}
    for item in items:
        if not isinstance(item, str):
            raise ScenarioError(f"--set {item!r}: expected a 'KEY=VALUE' string")
        key, sep, text = item.partition("=")
        key = key.strip()
        if not sep or not key:
            raise ScenarioError(f"--set {item!r}: expected KEY=VALUE, e.g. controller.gamma=2")
        _check_key(key, f"--set {item}")
        text = text.strip()
        try:
            value = tomllib.loads(f"v = {text}")["v"]
        except tomllib.TOMLDecodeError:
            value = text
        except RecursionError:
            raise ScenarioError(f"--set {key}: the value is nested too deeply (at most {MAX_NESTING})") from None
        check_nesting(value, f"--set {key}")
        out[key] = value
    return out


def _check_key(key, label: str) -> None:
    """A dotted key: names (``controller.gamma``) and list indices (``faults.0.start``), ASCII."""
    if not isinstance(key, str) or not key:
        raise ScenarioError(f"{label}: expected a dotted key such as controller.gamma, got {key!r}")
    for part in key.split("."):
        if not _KEY_PART.match(part):
            raise ScenarioError(
                f"{label}: {part!r} in {key!r} is neither a name (letters, digits, _) nor an index (0, 1, ...)"
            )


def _apply_override(raw: dict, key: str, value: Any, label: str) -> None:
    parts = key.split(".")
    node: Any = raw
    for depth, part in enumerate(parts[:-1]):
        where = ".".join(parts[: depth + 1])
        if isinstance(node, list):
            node = _list_item(node, part, where, label)
        elif isinstance(node, dict):
            node = node.setdefault(part, {})
        else:
            raise ScenarioError(f"{label}: override {key}: {'.'.join(parts[:depth])} is a value, not a table")
        if not isinstance(node, (dict, list)):
            raise ScenarioError(f"{label}: override {key}: {where} is a value, not a table")
    last = parts[-1]
    if isinstance(node, list):
        index = _index(node, last, key, label)
        node[index] = value
    else:
        node[last] = value


def normalise_key(key: str) -> str:
    """A dotted key in the one form that names its place: list indices without leading zeros
    (``faults.00.value`` is ``faults.0.value``), so that two spellings of one key are seen as one."""
    return ".".join(str(int(part)) if part.isascii() and part.isdigit() else part for part in key.split("."))


def _index(node: list, part: str, where: str, label: str) -> int:
    if not (part.isascii() and part.isdigit()) or int(part) >= len(node):
        raise ScenarioError(f"{label}: override {where}: index {part!r} out of range (0 to {len(node) - 1})")
    return int(part)


def _list_item(node: list, part: str, where: str, label: str):
    return node[_index(node, part, where, label)]


def _format_location(loc: tuple) -> str:
    out = ""
    for part in loc:
        out += f"[{part}]" if isinstance(part, int) else (f".{part}" if out else str(part))
    return out


def _section_model(model: type[BaseModel], part, raw) -> type[BaseModel] | None:
    """The model of field ``part`` of ``model`` (the named kind's section for ``controller``)."""
    if model is Scenario and part == "controller":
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


def _allowed_keys(loc: tuple, raw) -> tuple[list[str], str]:
    """Field names of the section at ``loc`` and what names it (for 'unknown key' messages)."""
    model: type[BaseModel] = Scenario
    node = raw
    what = ""
    for part in loc[:-1]:
        node = node[part] if isinstance(node, (Mapping, list)) and _has(node, part) else None
        if isinstance(part, int):
            continue
        if model is Scenario and part == "controller":
            kind = node.get("kind", DEFAULT_KIND) if isinstance(node, Mapping) else DEFAULT_KIND
            what = f" of controller kind {kind!r}"
        section = _section_model(model, part, node)
        if section is None:
            return [], ""
        model = section
    return list(model.model_fields), what


def _has(node, part) -> bool:
    if isinstance(node, Mapping):
        return part in node
    return isinstance(part, int) and 0 <= part < len(node)


def _clip_value(value) -> str:
    """The repr of a bad value, short: a 400-digit number or a long string must not fill the line."""
    text = repr(value)
    return text if len(text) <= 80 else text[:60] + f"... ({len(text):,} characters)"


_LONG_NUMBER = re.compile(r"\d{40,}")


def format_validation_error(label: str, exc: ValidationError, raw=None) -> str:
    """One line per problem, naming the key, the bad value and what is allowed."""
    lines = format_validation_lines(label, exc, raw)
    return "\n".join(_LONG_NUMBER.sub(lambda m: f"<a {len(m.group())}-digit number>", line) for line in lines)


def format_validation_lines(label: str, exc: ValidationError, raw=None) -> list[str]:
    lines = []
    for err in exc.errors(include_url=False):
        loc = tuple(err["loc"])
        where = _format_location(loc)
        msg = err["msg"].removeprefix("Value error, ")
        if err["type"] == "extra_forbidden":
            allowed, what = _allowed_keys(loc, raw or {})
            lines.append(
                f"{label}: unknown key {where!r}{what}" + (f"; allowed here: {', '.join(allowed)}" if allowed else "")
            )
        elif not loc or isinstance(err.get("input"), dict):
            lines.append(f"{label}: {(where + ': ') if where else ''}{msg}")
        else:
            lines.append(f"{label}: {where} = {_clip_value(err.get('input'))}: {msg}")
    return lines


def load_scenario(name_or_path: str | Path, overrides: Iterable[str] | Mapping[str, Any] | None = None) -> Scenario:
    """Load a preset (``"paper-case3"``) or a TOML file, apply dotted overrides, validate.

    Parameters
    ----------
    name_or_path : str or Path
        A name from :func:`preset_names` or the path of a scenario file.
    overrides : mapping or list of "KEY=VALUE", optional
        Dotted keys into the scenario (``{"controller.gamma": 3.0}``, ``["faults.0.start=6"]``).

    Raises
    ------
    ScenarioError
        For a missing file or preset, a TOML syntax error, an unknown key, or any invalid value.
    """
    label, raw = read_scenario(name_or_path, overrides)
    return validate_scenario(raw, label)


def read_scenario(
    name_or_path: str | Path, overrides: Iterable[str] | Mapping[str, Any] | None = None
) -> tuple[str, dict[str, Any]]:
    """``(label, raw)``: a preset or TOML file as a mapping with the overrides applied, not yet
    validated (what :func:`load_scenario` validates; an editor keeps it to change it further).

    Raises
    ------
    ScenarioError
        For a missing file or preset, a TOML syntax error or an override into a value.
    """
    label, text = _read_source(name_or_path)
    raw = parse_toml(text, label)
    apply_overrides(raw, parse_overrides(overrides), label)
    return label, raw


def apply_overrides(raw: dict, overrides: Mapping[str, Any], label: str = "scenario") -> dict:
    """Apply dotted overrides to a raw scenario mapping, in place.

    Setting ``controller.kind`` to another kind starts a fresh ``[controller]`` section of that
    kind (the old kind's keys are not the new one's), and setting ``plant.name`` to another plant a
    fresh ``[plant]`` section (its parameters and initial state); these are applied before the other
    overrides, so ``controller.kind=pid`` and ``controller.kp=50`` work in either order.
    """
    fresh = {"controller.kind": ("controller", "kind", DEFAULT_KIND), "plant.name": ("plant", "name", "two-pendulums")}
    items = sorted(overrides.items(), key=lambda item: item[0] not in fresh)
    for key, value in items:
        if key in fresh:
            section, field, default = fresh[key]
            current = raw[section] if isinstance(raw.get(section), dict) else {}
            if current.get(field, default) != value:
                raw[section] = {}
        _apply_override(raw, key, value, label)
    return raw


def validate_scenario(raw: Mapping[str, Any], label: str = "scenario") -> Scenario:
    """Validate a scenario given as a mapping (as read from TOML)."""
    if not isinstance(raw, Mapping):
        raise ScenarioError(f"{label}: expected a table of sections, got {type(raw).__name__}")
    try:
        return Scenario.model_validate(raw)
    except ValidationError as exc:
        raise ScenarioError(format_validation_error(label, exc, raw)) from None
    except ScenarioError:
        raise
    except (ArithmeticError, TypeError, ValueError, RecursionError, KeyError, IndexError) as exc:
        # a value of a type no validator expected there: still one line, never a traceback
        raise ScenarioError(f"{label}: invalid scenario ({type(exc).__name__}: {exc})") from None


def scenario_to_dict(scenario: Scenario) -> dict[str, Any]:
    return scenario.model_dump(mode="python", exclude_none=True)


def dump_scenario(scenario: Scenario) -> str:
    """The fully resolved scenario as TOML; loading it back reruns to the identical result."""
    return tomli_w.dumps(scenario_to_dict(scenario))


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

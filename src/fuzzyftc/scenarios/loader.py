"""Scenario files: presets, TOML loading, dotted overrides and the resolved dump.

This is the boundary: every problem with what a user gives (a file that is not there, not text,
not TOML; an override that does not parse; a key or value the schema refuses; a run too large to
allocate) becomes a :class:`ScenarioError`, a ``ValueError`` whose message says in one line which
key, which value and what is allowed. Nothing past it raises on input.
"""

from __future__ import annotations

import tomllib
from collections.abc import Iterable, Mapping
from importlib import resources
from pathlib import Path
from typing import Any

import tomli_w

from .errors import ScenarioError, exception_line, format_validation_errors
from .model import Scenario, scenario_to_dict, validate_scenario
from .overrides import MAX_NESTING, apply_overrides, check_nesting, normalise_key, parse_overrides

__all__ = [  # the boundary of scenario input, with the names it gathers from its neighbours
    "ScenarioError",
    "apply_overrides",
    "dump_scenario",
    "exception_line",
    "format_validation_errors",
    "load_scenario",
    "normalise_key",
    "parse_overrides",
    "parse_toml",
    "preset_names",
    "read_scenario",
    "read_source",
    "read_text_file",
    "scenario_to_dict",
    "validate_scenario",
]

MAX_FILE_BYTES = 4 * 1024 * 1024  # a scenario file is a few kB; a campaign file a few hundred


def preset_names() -> list[str]:
    """Names of the scenarios shipped with fuzzyftc (``paper-case1`` ...)."""
    folder = resources.files("fuzzyftc.scenarios") / "presets"
    return sorted(p.name[:-5] for p in folder.iterdir() if p.name.endswith(".toml"))


def read_source(name_or_path: str | Path) -> tuple[str, str]:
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
    label, text = read_source(name_or_path)
    raw = parse_toml(text, label)
    apply_overrides(raw, parse_overrides(overrides), label)
    return label, raw


def dump_scenario(scenario: Scenario) -> str:
    """The fully resolved scenario as TOML; loading it back reruns to the identical result."""
    return tomli_w.dumps(scenario_to_dict(scenario))

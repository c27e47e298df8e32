"""A scenario's controller as C99: the header and source of the sampled-mode step.

:func:`generate` packs the scenario's step (:mod:`fuzzyftc.export.step`), translates
:func:`~fuzzyftc.export.step.sampled_step` and everything it calls
(:mod:`fuzzyftc.export.translate`) and lays the data out as two structs:

- ``<prefix>_params``: every field the step only reads (gains, centres, ``P_i B_i``, the
  references, ``dt``), filled with the scenario's values in ``<prefix>_default_params``;
- ``<prefix>_state``: every field it writes (DAFFTTC: ``theta``, ``eps_hat``, ``sigma``, and the
  work buffers of the basis), set to the scenario's initial values by ``<prefix>_init``.

No dynamic allocation, no library but ``<math.h>``, fixed-size arrays sized from the scenario.
"""

from __future__ import annotations

import functools
import inspect
import math
import re
import textwrap
from dataclasses import dataclass, field

import numpy as np

from ..controllers.base import Controller
from ..scenarios.model import Scenario
from ..simulation.engine import check_memory, compile_scenario
from .step import SampledStep, pack_step, sampled_step
from .translate import (
    C_SCALAR,
    COUNTED,
    FLOAT,
    INT,
    LONG_CHECK,
    RESERVED,
    ArrayType,
    Program,
    StructRef,
    TranslationError,
    Val,
    array_dtype,
    emit_function,
    float_literal,
    helper_order,
    helper_sources,
    int_literal,
    literal,
    member_name,
    needs_64_bit_long,
    translate_settled,
)

COMPILE_FLAGS = "-std=c99 -O2 -Wall -Wextra -Werror -pedantic"


class ExportError(Exception):
    """A scenario whose controller cannot be exported (one line, naming why)."""


@dataclass
class Member:
    """One leaf of the parameter or state struct."""

    path: tuple  # field names from the step's root
    value: object  # np.ndarray or float
    dtype: str

    @property
    def shape(self) -> tuple:
        return tuple(self.value.shape) if isinstance(self.value, np.ndarray) else ()

    @property
    def count(self) -> int:
        return int(np.prod(self.shape, dtype=np.int64)) if self.shape else 1

    def bytes(self, long_size: int = 8) -> int:
        return self.count * (8 if self.dtype == FLOAT else long_size if self.dtype == INT else 4)


@dataclass
class CController:
    """The generated C of one scenario's controller."""

    prefix: str
    scenario: Scenario
    kind: str
    header: str
    source: str
    n_states: int
    n_inputs: int
    dt: float
    params: list = field(default_factory=list)  # Members of <prefix>_params
    state: list = field(default_factory=list)  # Members of <prefix>_state
    filtered: bool = False
    functions: int = 0

    @property
    def header_name(self) -> str:
        """The header's file name, ``<prefix>_controller.h``."""
        return f"{self.prefix}_controller.h"

    @property
    def source_name(self) -> str:
        """The source's file name, ``<prefix>_controller.c``."""
        return f"{self.prefix}_controller.c"

    def ram(self, long_size: int = 8) -> dict:
        """Bytes of the state and parameter structs' members (``long_size`` 8 on LP64, 4 on a
        32-bit microcontroller; no padding is needed, every member being 4 or 8 bytes wide)."""
        return {
            "state": sum(m.bytes(long_size) for m in self.state),
            "params": sum(m.bytes(long_size) for m in self.params),
        }


def sampled_scenario(scenario):
    """``scenario`` with ``sim.mode = "sampled"``: the exported step is the sampled-mode law."""
    from ..scenarios.loader import scenario_to_dict, validate_scenario

    if scenario.sim.mode == "sampled":
        return scenario
    raw = scenario_to_dict(scenario)
    raw["sim"]["mode"] = "sampled"
    return validate_scenario(raw, scenario.name)


MAX_PREFIX = 32  # characters: the file names (<prefix>_controller.h) and C names it starts stay short


def comment_text(text) -> str:
    """``text`` as it may stand inside a C ``/* */`` comment, for every user string the files
    quote (names, descriptions, configuration values, the comments of the data's fields).

    Characters outside printable ASCII are written as Python escapes (``\\n``, ``\\xe9``), and a
    space is put into ``*/``, ``/*`` and ``??`` (a trigraph), so that the text can neither end the
    comment nor draw a warning under ``-Werror`` (``-Wcomment``, ``-Wtrigraphs``, a null character).
    """
    printable = "".join(ch if " " <= ch <= "~" else ch.encode("unicode_escape").decode("ascii") for ch in str(text))
    return re.sub(r"\*(?=/)|/(?=\*)|\?(?=\?)", lambda match: match.group() + " ", printable)


def quoted(text) -> str:
    """``'text'`` for a comment (:func:`comment_text`)."""
    return f"'{comment_text(text)}'"


def check_prefix(prefix: str) -> str:
    if len(prefix) > MAX_PREFIX:
        raise ExportError(f"--prefix {prefix[:20]!r}... ({len(prefix)} characters): at most {MAX_PREFIX} characters")
    if not (prefix.isidentifier() and prefix.isascii() and prefix not in RESERVED and not prefix.startswith("_")):
        raise ExportError(f"--prefix {prefix!r}: must be a C identifier (letters, digits, underscores), not a keyword")
    return prefix


def translate_step(step: SampledStep, controller: Controller, prefix: str, count: bool = False):
    """Translate the step until the fields it writes and the intervals of its integers settle
    (the first pass finds them) -> ``(program, entry)``."""
    overrides = {"controller_output": controller.output, "controller_advance": controller.advance}
    n, q = int(np.sum(step.plant.orders)), int(step.orders.shape[0])
    args = [
        Val(type=StructRef((), step)),
        _array_argument(n),
        Val("t", FLOAT, names=frozenset({"t"})),
        _array_argument(q),
    ]

    def translate_once(mutable, param_bounds):
        program = Program(prefix, mutable, count=count, overrides=overrides, param_bounds=param_bounds)
        program.root_value = step
        program.names |= {
            f"{prefix}_{name}"
            for name in ("step", "init", "params", "state", "default_params", "op_counts", "op_counts_t")
        }
        entry = program.specialize(sampled_step, "step", args, "the sampled step", entry_name=f"{prefix}_step")
        return program, entry

    return translate_settled(translate_once)


def _array_argument(size: int) -> Val:
    return Val("array", ArrayType(FLOAT, (size,), ()), offset=literal(0))


def generate(scenario, prefix: str = "fz", count: bool = False) -> CController:
    """The C of ``scenario``'s controller step (its sampled mode, whatever ``sim.mode`` says).

    Parameters
    ----------
    scenario : Scenario
        A validated scenario.
    prefix : str
        Prefix of every public C name (``<prefix>_step``, ``<prefix>_state``, ...).
    count : bool
        Instrument every floating-point operation and ``math`` call with a counter (for the
        footprint, :mod:`fuzzyftc.export.footprint`); the counted code computes the same numbers.

    Raises
    ------
    ExportError
        If any function of the law uses a construct the translator cannot write as C, or the
        step's state and parameters would exceed :data:`fuzzyftc.limits.MAX_EXPORT_BYTES`.
    fuzzyftc.ScenarioError
        If packing the controller's data would allocate more memory than allowed
        (:func:`fuzzyftc.simulation.engine.check_memory`).
    """
    check_prefix(prefix)
    sampled = sampled_scenario(scenario)
    check_memory(sampled, 0)
    compiled = compile_scenario(sampled)
    controller = compiled.controller
    step = pack_step(compiled)
    try:
        program, entry = translate_step(step, controller, prefix, count)
        if (
            not step.filtered
            and ("uf",) in program.accessed
            and not (controller.uses_fuzzy and sampled.fuzzy.inputs == "state")
        ):
            step = step._replace(filtered=True)  # the law reads u_f: integrate the filter in the step
            program, entry = translate_step(step, controller, prefix, count)
    except TranslationError as exc:
        raise ExportError(f"controller {controller.kind!r} cannot be exported to C: {exc}") from None
    params, state = _members(program)
    _check_footprint(controller.kind, sampled, params, state)
    plant = compiled.plant
    header = _header(prefix, sampled, controller, plant, params, state, step, count)
    source = _source(prefix, sampled, program, entry, params, state, step, count)
    return CController(
        prefix=prefix,
        scenario=sampled,
        kind=controller.kind,
        header=header,
        source=source,
        n_states=plant.n_states,
        n_inputs=plant.q,
        dt=step.dt,
        params=params,
        state=state,
        filtered=step.filtered,
        functions=len(program.reachable(entry)),
    )


def _check_footprint(kind: str, scenario, params: list, state: list) -> None:
    """Refuse a step whose state and parameters exceed :data:`~fuzzyftc.limits.MAX_EXPORT_BYTES`."""
    from ..limits import MAX_EXPORT_BYTES

    state_bytes, params_bytes = sum(m.bytes() for m in state), sum(m.bytes() for m in params)
    if state_bytes + params_bytes > MAX_EXPORT_BYTES:
        mib = 1024**2
        raise ExportError(
            f"controller {kind!r} of {scenario.name!r} cannot be exported to C: its step would hold "
            f"{(state_bytes + params_bytes) / mib:.3g} MiB ({state_bytes:,} bytes of state, {params_bytes:,} of "
            f"parameters), above the limit of {MAX_EXPORT_BYTES / mib:g} MiB (fuzzyftc.limits.MAX_EXPORT_BYTES); "
            "use fewer fuzzy sets or inputs"
        )


# -- layout -------------------------------------------------------------------------------------


def _members(program: Program) -> tuple[list, list]:
    params: list[Member] = []
    state: list[Member] = []
    for path in sorted(program.accessed, key=lambda p: _field_order(program, p)):
        value = program.values[path]
        if isinstance(value, np.ndarray):
            dtype = array_dtype(value)
            if dtype is None:
                raise TranslationError(f"{'.'.join(path)}: arrays of {value.dtype} have no C type here")
            member = Member(path, value, dtype)
            (state if ("field",) + path in program.written else params).append(member)
        else:
            params.append(Member(path, float(value), FLOAT))
    return params, state


def _field_order(program, path):
    """Members in the order of the named tuples' fields."""
    order = []
    node = program.root_value
    for name in path:
        order.append(node._fields.index(name) if hasattr(node, "_fields") else 0)
        node = getattr(node, name) if hasattr(node, "_fields") else None
    return order


@functools.cache
def _field_comments(named_tuple_type) -> dict:
    """``field -> comment`` from the ``name: type  # comment`` lines of a named tuple's source."""
    try:
        source = inspect.getsource(named_tuple_type)
    except (OSError, TypeError):
        return {}
    out = {}
    for match in re.finditer(r"^\s+(\w+):[^#\n]*#\s*(.+)$", source, re.MULTILINE):
        out[match.group(1)] = comment_text(match.group(2).strip())
    return out


def _comment(root, path: tuple) -> str:
    """The comment of the field at ``path`` in its named tuple's definition, if it has one."""
    node = root
    for name in path[:-1]:
        node = getattr(node, name)
    return _field_comments(type(node)).get(path[-1], "")  # type: ignore[arg-type]  # a class is hashable


def _with_shape(shape: tuple, note: str) -> str:
    """``note`` with the symbolic shape it starts with, ``(q, N)``, replaced by the actual one."""
    actual = "(" + ", ".join(str(n) for n in shape) + ("," if len(shape) == 1 else "") + ")"
    if note.startswith("(") and ")" in note:
        note = note.split(")", 1)[1]
    return f"{actual} {note.strip()}".strip()


def _struct_definitions(prefix: str, kind: str, members: list, root=None) -> tuple[list[str], dict]:
    """``typedef struct`` text for ``members`` (nested like the named tuples), innermost first."""
    tree: dict = {}
    for m in members:
        node = tree
        for name in m.path[:-1]:
            node = node.setdefault(name, {})
        node[m.path[-1]] = m
    out: list[str] = []

    def walk(node, path):
        lines = []
        for name, child in node.items():
            if isinstance(child, dict):
                tname = walk(child, path + (name,))
                lines.append(f"    {tname} {member_name(name)};")
            else:
                note = _comment(root, child.path) if root is not None else ""
                if child.shape:
                    lines.append(
                        f"    {C_SCALAR[child.dtype]} {member_name(name)}[{child.count}];  "
                        f"/* {_with_shape(child.shape, note)} */"
                    )
                else:
                    comment = f"  /* {note} */" if note else ""
                    lines.append(f"    {C_SCALAR[child.dtype]} {member_name(name)};{comment}")
        tname = f"{prefix}_{kind}" + "".join(f"_{p}" for p in path)
        if not lines:
            lines.append("    int unused;  /* C has no empty structs */")
        out.append("typedef struct {\n" + "\n".join(lines) + f"\n}} {tname};")
        return tname

    walk(tree, ())
    return out, tree


def _values(member: Member) -> list[str]:
    flat = np.asarray(member.value).ravel()
    if member.dtype == FLOAT:
        return [float_literal(float(v)) for v in flat]
    return [int_literal(int(v)) for v in flat]


def _wrap(items: list[str], indent: str, width: int = 100) -> str:
    lines, line = [], ""
    for item in items:
        piece = item + ", "
        if line and len(indent) + len(line) + len(piece) > width:
            lines.append(indent + line.rstrip())
            line = ""
        line += piece
    if line:
        lines.append(indent + line.rstrip())
    return "\n".join(lines)


def _initializer(tree: dict, depth: int) -> str:
    pad = "    " * depth
    parts = []
    for name, child in tree.items():
        if isinstance(child, dict):
            parts.append(f"{pad}.{member_name(name)} = {{\n{_initializer(child, depth + 1)}\n{pad}}},")
        elif child.shape:
            parts.append(f"{pad}.{member_name(name)} = {{\n{_wrap(_values(child), pad + '    ')}\n{pad}}},")
        else:
            parts.append(f"{pad}.{member_name(name)} = {_values(child)[0]},")
    return "\n".join(parts) if parts else f"{pad}.unused = 0,"


# -- files --------------------------------------------------------------------------------------


def _describe_configuration(scenario) -> list[str]:
    config = scenario.controller
    lines = []
    for name in type(config).model_fields:
        value = getattr(config, name)
        lines.append(comment_text(f"{name} = {value!r}"))
    return lines


def _header(prefix, scenario, controller, plant, params, state, step, count) -> str:
    guard = f"{prefix.upper()}_CONTROLLER_H"
    P, S = f"{prefix}_params", f"{prefix}_state"
    param_structs, _ = _struct_definitions(prefix, "params", params, step)
    state_structs, _ = _struct_definitions(prefix, "state", state, step)
    n, q = plant.n_states, plant.q
    config = textwrap.fill(
        ", ".join(_describe_configuration(scenario)),
        width=96,
        initial_indent=" * Configuration: ",
        subsequent_indent=" *   ",
    )
    filter_note = (
        f"\n *   4. the Butterworth filter u_f (Fig. 1, order {scenario.filter.order}, cutoff "
        f"{scenario.filter.cutoff:g} rad/s), which the law reads, fed sat(u_k) (actuator limit), by RK4\n"
        f" *      with {step.substeps} substep(s) of dt / {step.substeps}, as the simulation integrates it."
        if step.filtered
        else ""
    )
    counts = ""
    if count:
        fields = "".join(f"    unsigned long {name};\n" for name in COUNTED)
        counts = (
            f"\n/* Operation counters of the instrumented build (fuzzyftc footprint). */\n"
            f"typedef struct {{\n{fields}}} {prefix}_op_counts_t;\n"
            f"extern {prefix}_op_counts_t {prefix}_op_counts;\n"
        )
    blocks = controller.states(scenario.controller, plant)
    state_names = comment_text(", ".join(f"{b.name}[{b.size}]" for b in blocks) or "none")
    states, inputs = comment_text(", ".join(plant.state_names)), comment_text(", ".join(plant.input_names))
    ram_state, ram_params = sum(m.bytes() for m in state), sum(m.bytes() for m in params)
    ram_state32, ram_params32 = sum(m.bytes(4) for m in state), sum(m.bytes(4) for m in params)
    return f"""/*
 * {prefix}_controller.h: the {quoted(controller.kind)} controller of scenario {quoted(scenario.name)}, as C99.
 *
 * Generated by fuzzyftc (fuzzyftc export-c) from the controller's own Python law, the same
 * functions the simulation compiles; regenerate rather than edit. No dynamic allocation, no
 * library but <math.h>, fixed-size arrays.
 *
 * Controller: {comment_text(controller.description)}.
 {config[1:]}.
 * Fixed in the code at export: the options that choose the law's branches (robust term,
 * leakage, shared basis) and every array size. Every other number is data in {P}.
 * Plant {quoted(plant.name)}: measured state z = [{states}], command u = [{inputs}].
 *
 * Discretisation (fuzzyftc sim.mode = "sampled", ambiguity A12): call {prefix}_step once per sample
 * t_k = k dt, dt = {float_literal(step.dt)} s, and hold u over [t_k, t_k + dt) (zero-order hold). It computes
 *   1. the reference y_d and its derivatives at t_k (eq. 39);
 *   2. u_k from the law at (t_k, z_k), and the rates r_k of the controller's states ({state_names});
 *   3. states_(k+1) = states_k + dt r_k (forward Euler), then the controller's own update with the
 *      Euler weights (dt, 0, 0, 0) (DAFFTTC and adaptive-fuzzy: theta by eq. (16), projections).{filter_note}
 *
 * Memory: state {ram_state} bytes, parameters {ram_params} bytes with an 8-byte long (64-bit hosts);
 * {ram_state32} and {ram_params32} bytes with a 4-byte long (32-bit microcontrollers).
 *
 * Use:
 *   {S} state;
 *   {prefix}_init(&state);
 *   every dt:  {prefix}_step(&state, &{prefix}_default_params, z, t, u);
 * The parameters may be any {P} filled at run time (e.g. from flash), with the same array sizes.
 *
 * Build and replay the recorded trajectory of the simulation:
 *   cc {COMPILE_FLAGS} {prefix}_controller.c {prefix}_replay.c -lm -o {prefix}_replay
 *   ./{prefix}_replay {prefix}_trajectory.csv
 */
#ifndef {guard}
#define {guard}

#define {prefix.upper()}_N_STATES {n}  /* entries of z */
#define {prefix.upper()}_N_INPUTS {q}  /* entries of u */
#define {prefix.upper()}_SAMPLE_TIME {float_literal(step.dt)}  /* dt [s] of the default parameters */

/* Parameters: read only by the step. */
{chr(10).join(param_structs)}

/* State: written by the step; {prefix}_init sets the scenario's initial values. */
{chr(10).join(state_structs)}
{counts}
/* The scenario's parameters. */
extern const {P} {prefix}_default_params;

/* The controller's initial state (eps_hat(0), sigma(0), theta(0), ... of the scenario). */
void {prefix}_init({S} *S);

/* One sample: u[{q}] from the measured state z[{n}] at time t [s]; advances S to the next sample. */
void {prefix}_step({S} *S, const {P} *P, const double z[{n}], double t, double u[{q}]);

#endif /* {guard} */
"""


def _source(prefix, scenario, program, entry, params, state, step, count) -> str:
    P, S = f"{prefix}_params", f"{prefix}_state"
    _, ptree = _struct_definitions(prefix, "params", params)
    helpers = helper_sources(prefix)
    parts = [
        f"/* {prefix}_controller.c: generated by fuzzyftc from scenario {quoted(scenario.name)}; see "
        f"{prefix}_controller.h. */",
        "#include <math.h>",
        "",
        f'#include "{prefix}_controller.h"',
        "",
    ]
    if count:
        parts += [f"{prefix}_op_counts_t {prefix}_op_counts;", ""]
    for name in helper_order(program.helpers):
        parts += [helpers[name], ""]
    for cname, (dtype, values) in sorted(program.tables.items()):
        items = [float_literal(float(v)) if dtype == FLOAT else int_literal(int(v)) for v in values]
        parts += [f"static const {C_SCALAR[dtype]} {cname}[{len(values)}] = {{{', '.join(items)}}};", ""]
    parts += [f"const {P} {prefix}_default_params = {{\n{_initializer(ptree, 1)}\n}};", ""]
    # initial state tables and the fills of uniform arrays
    init_lines, tables = [], []
    for m in state:
        access = "S->" + ".".join(member_name(p) for p in m.path)
        values = np.asarray(m.value).ravel()
        if (
            values.size
            and np.all(values == values[0])
            and not (m.dtype == FLOAT and math.isnan(values[0]))
            and np.signbit(values).all() == np.signbit(values[0])
        ):
            first = _values(Member(m.path, values[:1], m.dtype))[0]
            init_lines.append(f"    for (i = 0; i < {m.count}; ++i) {{\n        {access}[i] = {first};\n    }}")
        else:
            tname = f"{prefix}_initial_" + "_".join(m.path)
            tables.append(f"static const {C_SCALAR[m.dtype]} {tname}[{m.count}] = {{\n{_wrap(_values(m), '    ')}\n}};")
            init_lines.append(f"    for (i = 0; i < {m.count}; ++i) {{\n        {access}[i] = {tname}[i];\n    }}")
    if tables:
        parts += tables + [""]
    for spec in program.reachable(entry):
        if spec is entry:
            continue
        parts += [emit_function(spec, prefix), ""]
    parts += [f"void {prefix}_init({S} *S)\n{{\n    long i;\n" + "\n".join(init_lines) + "\n}", ""]
    used = {entry.params[i][0] for i in entry.used}
    z_const = "" if any(entry.params[i][0] == "z" for i in entry.written) else "const "
    unused = [name for name, flag in (("S", entry.uses_S), ("P", entry.uses_P)) if not flag]
    unused += [name for name in ("z", "t", "u") if name not in used]
    n, q = int(np.sum(step.plant.orders)), int(step.orders.shape[0])
    signature = f"void {prefix}_step({S} *S, const {P} *P, {z_const}double z[{n}], double t, double u[{q}])"
    parts += [emit_function(entry, prefix, signature=signature, void_params=unused), ""]
    code = "\n".join(parts[1:])
    if needs_64_bit_long(code, program.helpers):
        parts[4:4] = [LONG_CHECK.format(prefix=prefix), ""]
    return "\n".join(parts)

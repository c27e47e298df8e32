"""The generated C in closed loop with the simulated plant, against the kernel's own sampled mode.

:func:`closed_loop_check` compiles the exported source with the system C compiler into a shared
library, loads it with :mod:`ctypes`, and runs the compiled loop of
:mod:`fuzzyftc.simulation.kernel` (same plant, faults, disturbance, noise, sampled-mode
integration) with a controller whose ``output`` calls the C ``<prefix>_step`` through a function
pointer: the C controller in place of the Numba law, and nothing else changed. The trajectory is
compared with the kernel's run of the scenario itself (``sim.mode = "sampled"``).

The C step advances its states inside the call, so this controller has no states for the loop to
integrate; in sampled mode the loop calls ``output`` once per sample, at stage 0, which is what
the C step is.
"""

from __future__ import annotations

import ctypes
import dataclasses
import hashlib
import math
import shutil
import subprocess
from pathlib import Path
from typing import Any, NamedTuple

import numba
import numba.experimental.function_type
import numpy as np
from numba import types

from ..controllers.base import Controller, ControllerConfig
from ..simulation.engine import check_memory, compile_scenario, run_compiled
from .c_code import CController, ExportError, generate, sampled_scenario

#: ``void <prefix>_step(state *, const params *, const double *z, double t, double *u)`` as Numba
#: calls it: pointers passed as addresses (the same registers on every ABI Numba targets)
STEP_SIGNATURE = types.void(types.uintp, types.uintp, types.uintp, types.float64, types.uintp)


class CompilerError(ExportError):
    """No C compiler, or the generated code did not compile (the message has its first error)."""


def find_compiler(compiler: str | None = None) -> str:
    for name in [compiler] if compiler else ["cc", "gcc", "clang"]:
        path = shutil.which(name)
        if path:
            return path
    raise CompilerError(f"no C compiler found ({compiler or 'cc, gcc, clang'}); install one or pass --compiler")


def compile_c(sources: list[Path], output: Path, flags: list[str], compiler: str | None = None) -> Path:
    """Run the C compiler; raises :class:`CompilerError` with its first error line."""
    command = [find_compiler(compiler), *flags, *map(str, sources), "-o", str(output), "-lm"]
    done = subprocess.run(command, capture_output=True, text=True)
    if done.returncode != 0:
        first = next((line for line in done.stderr.splitlines() if "error" in line), done.stderr.strip()[:300])
        raise CompilerError(f"{' '.join(Path(c).name for c in command[:1])} failed: {first}")
    return output


class FunctionPointer(numba.types.WrapperAddressProtocol):
    """A C function of ``STEP_SIGNATURE`` at a fixed address, as a Numba first-class function."""

    def __init__(self, address: int):
        self.address = address

    def __wrapper_address__(self):
        return self.address

    def signature(self):
        return STEP_SIGNATURE


class CompiledStepData(NamedTuple):
    step: Any  # the C <prefix>_step
    state: np.ndarray  # (sizeof state,) uint8: the C state struct, set by <prefix>_init
    params: np.ndarray  # (1,) uintp: address of the C parameter struct


class CompiledStepConfig(ControllerConfig):
    kind: str = "compiled-c-step"


class CompiledStep(Controller):
    """The exported C step as a controller of the compiled loop (not registered as a kind)."""

    kind = "compiled-c-step"
    description = "the exported C controller step, called from the compiled loop"
    Config = CompiledStepConfig
    Data = CompiledStepData

    @staticmethod
    def output(data, stage, h, t, z, uf, yd, states, rates, u, plant):
        data.step(data.state.ctypes.data, data.params[0], z.ctypes.data, t, u.ctypes.data)

    @staticmethod
    def advance(data, weights, states):
        pass

    @staticmethod
    def log(data, states, out):
        pass


@dataclasses.dataclass
class ClosedLoopCheck:
    """Largest differences between the C controller's closed loop and the kernel's, over a run."""

    scenario: str
    kind: str
    samples: int
    max_state_difference: float  # max |x_C - x_kernel| over samples and states
    max_command_difference: float  # max |u_C - u_kernel|
    max_applied_difference: float  # max |u^f_C - u^f_kernel| (after the limit and the faults)
    library: Path
    scenario_used: Any = None  # the scenario as run (sampled mode)

    @property
    def max_difference(self) -> float:
        """The largest of the state, command and applied-input differences."""
        return max(self.max_state_difference, self.max_command_difference, self.max_applied_difference)


def build_library(generated: CController, folder: Path, compiler: str | None = None) -> Path:
    """Write the generated files into ``folder`` and compile them to a shared library with a
    two-function shim that tells Python the state's size and where the default parameters are."""
    folder = Path(folder)
    folder.mkdir(parents=True, exist_ok=True)
    p = generated.prefix
    (folder / generated.header_name).write_text(generated.header)
    (folder / generated.source_name).write_text(generated.source)
    shim = folder / f"{p}_check_shim.c"
    shim.write_text(
        f'#include "{generated.header_name}"\n'
        f"unsigned long {p}_check_state_size(void) {{ return sizeof({p}_state); }}\n"
        f"const void *{p}_check_params(void) {{ return &{p}_default_params; }}\n"
    )
    # named by its content: a process that loaded one library cannot load another from the same path
    digest = hashlib.sha256((generated.header + generated.source).encode()).hexdigest()[:12]
    library = folder / f"lib{p}_controller_{digest}.so"
    return compile_c([folder / generated.source_name, shim], library, ["-std=c99", "-O2", "-shared", "-fPIC"], compiler)


def load_step(library: Path, prefix: str) -> tuple[CompiledStepData, ctypes.CDLL]:
    """The C step as the loop's controller data, its state set by ``<prefix>_init``."""
    lib = ctypes.CDLL(str(library))
    size = getattr(lib, f"{prefix}_check_state_size")
    size.restype = ctypes.c_ulong
    params = getattr(lib, f"{prefix}_check_params")
    params.restype = ctypes.c_void_p
    init = getattr(lib, f"{prefix}_init")
    init.argtypes = [ctypes.c_void_p]
    state = np.zeros(size(), dtype=np.uint8)
    init(state.ctypes.data)
    address = ctypes.cast(getattr(lib, f"{prefix}_step"), ctypes.c_void_p).value
    if address is None:
        raise ExportError(f"{library}: {prefix}_step is not in the library")
    data = CompiledStepData(step=FunctionPointer(address), state=state, params=np.array([params()], dtype=np.uintp))
    return data, lib


def run_with_c(compiled, data: CompiledStepData, log_every: int = 1):
    """Run the compiled scenario with the C step in place of its controller."""
    plant, nf = compiled.plant, compiled.loop.filter_den.size
    # runs=0: the C step's data is used as given (run_compiled repacks a controller's data on reruns)
    with_c = dataclasses.replace(
        compiled,
        controller=CompiledStep(),
        controller_data=data,
        Z0=compiled.Z0[: plant.n_states + plant.q * nf].copy(),
        state_blocks=(),
        runs=0,
    )
    return run_compiled(with_c, log_every)


def one_ulp_sensitivity(scenario) -> tuple[float, float]:
    """How much the loop itself amplifies rounding: the kernel's sampled mode against itself with
    ``x(0)[0]`` moved to the next double -> ``(max |x - x'|, first time it exceeds 1e-9 [s])``
    (``inf`` if never). Where this grows to the size of the trajectory, so does any last-bit
    difference between two implementations of the controller."""
    compiled = compile_scenario(sampled_scenario(scenario))
    moved = compiled.Z0.copy()
    moved[0] = np.nextafter(moved[0], np.inf)
    a = run_compiled(compiled, 1)
    b = run_compiled(dataclasses.replace(compiled, Z0=moved), 1)
    rows = min(a.samples, b.samples)
    difference = np.max(np.abs(a.x[:rows] - b.x[:rows]), axis=1)
    beyond = np.flatnonzero(difference > 1e-9)
    return float(difference.max()), float(a.t[beyond[0]]) if beyond.size else math.inf


def closed_loop_check(scenario, folder: Path, prefix: str = "fz", compiler: str | None = None) -> ClosedLoopCheck:
    """Export ``scenario``'s controller, compile it, and run it in closed loop against the kernel.

    Parameters
    ----------
    scenario : Scenario
        Any validated scenario; it is run in sampled mode (the exported step's discretisation).
    folder : Path
        Where the C files and the shared library are written.

    Returns
    -------
    ClosedLoopCheck
        The largest absolute differences of the state, the command and the applied input.

    Raises
    ------
    fuzzyftc.export.ExportError
        If the controller cannot be exported or the C does not compile.
    fuzzyftc.ScenarioError
        If the two runs would allocate more memory than allowed (``FUZZYFTC_MEMORY_LIMIT``).
    """
    generated = generate(scenario, prefix)
    check_memory(generated.scenario, 1, runs=2)  # the kernel's trajectory and the C's, side by side
    library = build_library(generated, folder, compiler)
    data, _lib = load_step(library, prefix)  # the CDLL stays loaded while _lib lives
    compiled = compile_scenario(generated.scenario)
    kernel = run_compiled(compiled, 1)
    with_c = run_with_c(compiled, data)
    if with_c.samples != kernel.samples:
        raise ExportError(
            f"the C controller's run has {with_c.samples} samples, the kernel's {kernel.samples} "
            f"(outcomes: {with_c.outcome}, {kernel.outcome})"
        )

    def largest(a, b):
        return float(np.max(np.abs(a - b))) if a.size else 0.0

    return ClosedLoopCheck(
        scenario=generated.scenario.name,
        kind=generated.kind,
        samples=kernel.samples,
        max_state_difference=largest(with_c.x, kernel.x),
        max_command_difference=largest(with_c.u, kernel.u),
        max_applied_difference=largest(with_c.ua, kernel.ua),
        library=library,
        scenario_used=generated.scenario,
    )

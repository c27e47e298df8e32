"""What the exported step costs: memory, object code, operations and time per step.

- **Memory**: ``sizeof`` of the state and parameter structs, as compiled here (LP64), and the
  same members with a 4-byte ``long`` (a 32-bit microcontroller).
- **Object code**: ``size`` of ``<prefix>_controller.c`` compiled with ``-O2`` for this machine,
  and, when ``arm-none-eabi-gcc`` and newlib are installed, for a Cortex-M7, alone and linked into
  the smallest program that runs it (with newlib's ``libm``).
- **Operations per step**: counted, not estimated: the instrumented build
  (:func:`fuzzyftc.export.c_code.generate` with ``count=True``) increments a counter at every
  floating-point ``+ - * /``, comparison and ``math`` call of the translated law, and a harness
  replays the recorded trajectory through it (mean and largest count over the steps).
- **Time per step**: the uninstrumented build at ``-O2`` replaying the trajectory, best of several
  repetitions (the machine is shared, so the best run is the least disturbed one).
- **On a microcontroller**: the counts times cycles per operation of :data:`CYCLE_MODELS`, an
  estimate whose assumptions are stated there and in docs/export_c.md.
"""

from __future__ import annotations

import shutil
import subprocess
from dataclasses import dataclass, field
from pathlib import Path

from .c_code import COMPILE_FLAGS, generate
from .closed_loop import compile_c, find_compiler
from .files import export_c
from .translate import COUNTED

#: Cycles per operation assumed for the estimate (docs/export_c.md gives the reasoning). Loads of
#: the operands are folded into the add and multiply costs: the step's long loops stream theta and
#: the basis from memory, one or two loads per multiply-add.
CYCLE_MODELS = {
    "Cortex-M7, double-precision FPU (FPv5-D16), 216 MHz": {
        "clock_hz": 216e6,
        "add": 2,
        "mul": 2,
        "fma": 4,  # one vfma.f64 (GCC emits it inline for the FPv5-D16)
        "div": 30,
        "compare": 2,
        "exp": 120,
        "sqrt": 30,
        "tanh": 150,
        "sin": 120,
        "cos": 120,
        "other": 120,
    },
    "Cortex-M4F, single-precision FPU (double in software), 168 MHz": {
        "clock_hz": 168e6,
        "add": 60,
        "mul": 55,
        "fma": 115,  # no double FPU: a software multiply, then an add (newlib's fma)
        "div": 180,
        "compare": 30,
        "exp": 2500,
        "sqrt": 600,
        "tanh": 3000,
        "sin": 2500,
        "cos": 2500,
        "other": 2500,
    },
}

ARM_FLAGS = ["-mcpu=cortex-m7", "-mthumb", "-mfpu=fpv5-d16", "-mfloat-abi=hard"]


@dataclass
class Footprint:
    scenario: str
    kind: str
    rules: int | None
    state_bytes: int  # sizeof(state) here
    params_bytes: int
    state_bytes_32: int  # with a 4-byte long
    params_bytes_32: int
    object_size: dict  # text, data, bss of the -O2 object here
    arm_object_size: dict | None  # the same for a Cortex-M7, if arm-none-eabi-gcc is installed
    arm_image_size: dict | None  # a whole Cortex-M7 program: the step, a loop calling it, newlib's libm
    operations: dict  # name -> mean count per step
    operations_max: dict  # name -> largest count in one step
    ns_per_step: float | None
    samples: int
    largest_members: list = field(default_factory=list)  # (name, bytes) of the state's largest members

    @property
    def flops(self) -> float:
        return sum(self.operations.get(k, 0.0) for k in ("add", "mul", "div"))

    @property
    def transcendental(self) -> dict:
        return {k: v for k, v in self.operations.items() if k not in ("add", "mul", "div", "compare") and v}

    def cycles(self, model: dict) -> float:
        """Estimated cycles per step: the mean counts times ``model``'s cycles per operation."""
        return sum(count * model.get(name, model["other"]) for name, count in self.operations.items())


def _harness(prefix: str, count: bool) -> str:
    """A host program that loads the trajectory, then counts operations or times the step."""
    P = prefix.upper()
    names = COUNTED
    if count:
        report = "\n".join(
            f"        delta = {prefix}_op_counts.{n} - before[{k}]; totals[{k}] += delta; "
            f"if (delta > largest[{k}]) largest[{k}] = delta;"
            for k, n in enumerate(names)
        )
        snapshot = "\n".join(f"        before[{k}] = {prefix}_op_counts.{n};" for k, n in enumerate(names))
        slots = len(names)
        body = f"""    unsigned long before[{slots}], totals[{slots}] = {{0}}, largest[{slots}] = {{0}}, delta;
    static const char *names[{len(names)}] = {{{", ".join(f'"{n}"' for n in names)}}};
    {prefix}_init(&state);
    for (k = 0; k < rows; ++k) {{
{snapshot}
        {prefix}_step(&state, &{prefix}_default_params, data + k * COLUMNS + 1, data[k * COLUMNS], u);
{report}
    }}
    for (c = 0; c < {len(names)}; ++c) {{
        printf("%s %.6f %lu\\n", names[c], (double)totals[c] / (double)rows, largest[c]);
    }}"""
    else:
        body = f"""    double best = 1e300, checksum = 0.0;
    long r;
    for (r = 0; r < repeats; ++r) {{
        struct timespec start, stop;
        double seconds;
        {prefix}_init(&state);
        clock_gettime(CLOCK_MONOTONIC, &start);
        for (k = 0; k < rows; ++k) {{
            {prefix}_step(&state, &{prefix}_default_params, data + k * COLUMNS + 1, data[k * COLUMNS], u);
            checksum += u[0];
        }}
        clock_gettime(CLOCK_MONOTONIC, &stop);
        seconds = (double)(stop.tv_sec - start.tv_sec) + 1e-9 * (double)(stop.tv_nsec - start.tv_nsec);
        if (seconds < best) best = seconds;
    }}
    printf("ns_per_step %.3f\\nchecksum %.17g\\n", 1e9 * best / (double)rows, checksum);"""
    return f"""#define _POSIX_C_SOURCE 199309L
#include <math.h>
#include <stdio.h>
#include <stdlib.h>
#include <time.h>

#include "{prefix}_controller.h"

#define COLUMNS (1 + {P}_N_STATES + {P}_N_INPUTS)

static {prefix}_state state;

int main(int argc, char **argv)
{{
    char line[64 * COLUMNS];
    long rows = 0, capacity = 1024, k, repeats = argc > 2 ? atol(argv[2]) : 1;
    double *data = malloc(sizeof(double) * COLUMNS * capacity), u[{P}_N_INPUTS];
    FILE *file = fopen(argv[1], "r");
    int c;
    if (file == NULL || data == NULL || fgets(line, sizeof line, file) == NULL) return 2;
    while (fgets(line, sizeof line, file) != NULL) {{
        char *p = line, *end;
        if (rows == capacity) {{
            capacity *= 2;
            data = realloc(data, sizeof(double) * COLUMNS * capacity);
            if (data == NULL) return 2;
        }}
        for (c = 0; c < COLUMNS; ++c) {{
            data[rows * COLUMNS + c] = strtod(p, &end);
            p = (*end == ',') ? end + 1 : end;
        }}
        ++rows;
    }}
    fclose(file);
    (void)repeats;
{body}
    printf("sizeof_state %lu\\nsizeof_params %lu\\n", (unsigned long)sizeof({prefix}_state),
           (unsigned long)sizeof({prefix}_params));
    free(data);
    return 0;
}}
"""


def _firmware(prefix: str) -> str:
    """The smallest program that runs the step forever on a microcontroller (for its linked size)."""
    P = prefix.upper()
    return f"""#include "{prefix}_controller.h"

static {prefix}_state state;
volatile double measured[{P}_N_STATES], command[{P}_N_INPUTS], now;

int main(void)
{{
    double z[{P}_N_STATES], u[{P}_N_INPUTS];
    int i;
    {prefix}_init(&state);
    for (;;) {{
        for (i = 0; i < {P}_N_STATES; ++i) z[i] = measured[i];
        {prefix}_step(&state, &{prefix}_default_params, z, now, u);
        for (i = 0; i < {P}_N_INPUTS; ++i) command[i] = u[i];
    }}
}}
"""


def arm_sizes(source: Path, prefix: str, folder: Path) -> tuple[dict | None, dict | None]:
    """``size`` of the object and of a linked program (newlib, ``nosys.specs``) for a Cortex-M7,
    or ``None`` where ``arm-none-eabi-gcc`` or its C library is not installed."""
    if not shutil.which("arm-none-eabi-gcc"):
        return None, None
    try:
        obj = object_size(source, folder, "arm-none-eabi-gcc", ARM_FLAGS)
    except subprocess.CalledProcessError:  # the compiler without its C library's headers
        return None, None
    main = folder / "firmware.c"
    main.write_text(_firmware(prefix))
    image = folder / "firmware.elf"
    command = [
        "arm-none-eabi-gcc",
        "-std=c99",
        "-O2",
        *ARM_FLAGS,
        str(source),
        str(main),
        "-lm",
        "--specs=nosys.specs",
        "-o",
        str(image),
    ]
    if subprocess.run(command, capture_output=True).returncode != 0:
        return obj, None
    lines = subprocess.run(["arm-none-eabi-size", str(image)], capture_output=True, text=True).stdout.splitlines()
    text, data, bss = (int(v) for v in lines[1].split()[:3])
    return obj, {"text": text, "data": data, "bss": bss}


def _run(program: Path, *args) -> dict:
    done = subprocess.run([str(program), *map(str, args)], capture_output=True, text=True, check=True)
    out = {}
    for line in done.stdout.splitlines():
        parts = line.split()
        out[parts[0]] = [float(p) for p in parts[1:]]
    return out


def object_size(source: Path, folder: Path, compiler: str | None = None, flags=None) -> dict:
    """Sections of ``source`` compiled to an object with ``-O2`` (``size -A``): ``code`` (.text),
    ``constants`` (.rodata: the default parameters and the code's literals), ``data``, ``bss``."""
    obj = folder / (source.stem + (".arm.o" if flags else ".o"))
    command = [find_compiler(compiler), "-std=c99", "-O2", *(flags or []), "-c", str(source), "-o", str(obj)]
    subprocess.run(command, capture_output=True, text=True, check=True)
    size_tool = shutil.which("arm-none-eabi-size" if flags else "size") or "size"
    listing = subprocess.run([size_tool, "-A", str(obj)], capture_output=True, text=True, check=True).stdout
    sections = {}
    for line in listing.splitlines():
        parts = line.split()
        if len(parts) >= 2 and parts[0].startswith(".") and parts[1].isdigit():
            sections[parts[0]] = int(parts[1])
    return {
        "code": sections.get(".text", 0),
        "constants": sum(v for k, v in sections.items() if k.startswith(".rodata")),
        "data": sections.get(".data", 0),
        "bss": sections.get(".bss", 0),
    }


def operation_counts(scenario, folder: Path, prefix: str = "fz", compiler: str | None = None, files=None):
    """Operations per step of the instrumented build replaying the recorded trajectory ->
    ``(mean per step, largest in one step, samples)``, dicts keyed by :data:`COUNTED`.
    ``files``: the scenario's :func:`~fuzzyftc.export.files.export_c` output, if already written."""
    folder = Path(folder)
    files = files or export_c(scenario, folder / "plain", prefix)
    counted = generate(scenario, prefix, count=True)
    count_folder = folder / "counted"
    count_folder.mkdir(parents=True, exist_ok=True)
    (count_folder / counted.header_name).write_text(counted.header)
    (count_folder / counted.source_name).write_text(counted.source)
    (count_folder / "count.c").write_text(_harness(prefix, True))
    counter = compile_c(
        [count_folder / counted.source_name, count_folder / "count.c"],
        count_folder / "count",
        COMPILE_FLAGS.split(),
        compiler,
    )
    counts = _run(counter, files.trajectory)
    return (
        {name: counts[name][0] for name in COUNTED},
        {name: int(counts[name][1]) for name in COUNTED},
        files.samples,
    )


def measure(
    scenario, folder: Path, prefix: str = "fz", compiler: str | None = None, timing: bool = True, repeats: int = 20
) -> Footprint:
    """The footprint of ``scenario``'s exported step (writes into ``folder``)."""
    folder = Path(folder)
    files = export_c(scenario, folder / "plain", prefix)
    mean, largest_counts, samples = operation_counts(scenario, folder, prefix, compiler, files)
    (files.folder / "timing.c").write_text(_harness(prefix, False))
    timer = compile_c(
        [files.source, files.folder / "timing.c"], files.folder / "timing", COMPILE_FLAGS.split(), compiler
    )
    timed = _run(timer, files.trajectory, repeats if timing else 1)
    ns = timed["ns_per_step"][0] if timing else None
    arm, image = arm_sizes(files.source, prefix, files.folder)
    g = files.generated
    fuzzy = getattr(g.scenario, "fuzzy", None)
    rules = None
    if g.kind in ("daffttc", "adaptive-fuzzy") and fuzzy is not None:
        rules = 1
        for centers in fuzzy.centers:
            rules *= len(centers)
        if fuzzy.inputs != "state":
            rules *= len(fuzzy.filtered_centers)
    ram32 = g.ram(4)
    largest = sorted(((".".join(m.path), m.bytes()) for m in g.state), key=lambda item: -item[1])[:4]
    return Footprint(
        scenario=g.scenario.name,
        kind=g.kind,
        rules=rules,
        state_bytes=int(timed["sizeof_state"][0]),
        params_bytes=int(timed["sizeof_params"][0]),
        state_bytes_32=ram32["state"],
        params_bytes_32=ram32["params"],
        object_size=object_size(files.source, files.folder, compiler),
        arm_object_size=arm,
        arm_image_size=image,
        operations=mean,
        operations_max=largest_counts,
        ns_per_step=ns,
        samples=samples,
        largest_members=largest,
    )

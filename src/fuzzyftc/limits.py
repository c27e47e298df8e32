"""Caps on the work and memory one scenario may ask for, each refused with a message naming the key.

They are far beyond what the paper or a study needs (the paper's runs are 2,001 samples of 625
rules) and well below what would exhaust the machine or hang the command line. The memory a run
will allocate is estimated before it allocates anything (:func:`fuzzyftc.simulation.engine.
estimated_bytes`); ``FUZZYFTC_MEMORY_LIMIT`` (bytes, or with a k/M/G suffix) moves that limit.
A campaign's runs are counted from its file before anything is built (:mod:`fuzzyftc.campaigns.spec`)
and capped at :data:`DEFAULT_MAX_RUNS`; ``FUZZYFTC_MAX_RUNS`` moves that cap.
"""

from __future__ import annotations

import os

MAX_STEPS = 100_000_000  # samples of one run: about five minutes of the paper's loop
MAX_SUBSTEPS = 10_000  # RK4 substeps of the plant per sample in sampled mode
MAX_RULES = 1_000_000  # fuzzy rules of one subsystem (the product of the sets per input)
MAX_EXPRESSION_LENGTH = 10_000  # characters of one fault expression
MAX_FAULTS = 1_000  # actuator and sensor faults of one scenario
MAX_SEED = 2**63 - 1  # seeds fit a signed 64-bit column (campaign tables)
# the state and parameters of a controller exported as C (RAM and flash of the target): 800 times
# the paper's 625-rule DAFFTTC (20 KB), more than a microcontroller has
MAX_EXPORT_BYTES = 16 * 1024**2
DEFAULT_MEMORY_FRACTION = 0.5  # of the machine's memory, for one run's arrays
DEFAULT_MAX_RUNS = 10_000_000  # runs of one campaign: about ten hours of the paper's loop on 100 cores
MAX_AXIS_VALUES = 10_000  # values of one campaign grid axis (each is validated before any run)


def memory_limit() -> int:
    """Bytes one run may allocate: ``FUZZYFTC_MEMORY_LIMIT`` or half the machine's memory."""
    text = os.environ.get("FUZZYFTC_MEMORY_LIMIT", "").strip()
    if text:
        scale = {"k": 1024, "m": 1024**2, "g": 1024**3, "t": 1024**4}.get(text[-1].lower(), 1)
        try:
            return int(float(text[:-1] if scale > 1 else text) * scale)
        except ValueError:
            raise ValueError(f"FUZZYFTC_MEMORY_LIMIT = {text!r}: expected bytes, e.g. 4000000000 or 4G") from None
    try:
        total = os.sysconf("SC_PAGE_SIZE") * os.sysconf("SC_PHYS_PAGES")
    except (ValueError, OSError, AttributeError):
        total = 8 * 1024**3
    return int(DEFAULT_MEMORY_FRACTION * total)


def max_campaign_runs() -> int:
    """Runs one campaign may have: ``FUZZYFTC_MAX_RUNS`` (a positive integer) or :data:`DEFAULT_MAX_RUNS`."""
    text = os.environ.get("FUZZYFTC_MAX_RUNS", "").strip().replace("_", "")
    if not text:
        return DEFAULT_MAX_RUNS
    if not (text.isascii() and text.isdigit()) or int(text) < 1:
        raise ValueError(f"FUZZYFTC_MAX_RUNS = {text!r}: expected a positive integer, e.g. 100000000")
    return int(text)

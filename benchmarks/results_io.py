"""Where the benchmarks write their JSON: benchmarks/results/NAME.json (NAME_quick.json for --quick).

``FUZZYFTC_BENCHMARK_RESULTS`` names another folder (the test suite sets it to a temporary one, so
that running the benchmarks from the tests never writes into the source tree).
"""

import json
import os
from pathlib import Path

RESULTS = Path(os.environ.get("FUZZYFTC_BENCHMARK_RESULTS") or Path(__file__).parent / "results")


def save(name: str, data, quick: bool) -> Path:
    RESULTS.mkdir(parents=True, exist_ok=True)
    path = RESULTS / (f"{name}_quick.json" if quick else f"{name}.json")
    path.write_text(json.dumps(data, indent=2) + "\n")
    return path

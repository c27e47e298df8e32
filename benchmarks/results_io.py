"""Where the benchmarks write their JSON: benchmarks/results/NAME.json (NAME_quick.json for --quick)."""

import json
from pathlib import Path

RESULTS = Path(__file__).parent / "results"


def save(name: str, data, quick: bool) -> Path:
    RESULTS.mkdir(exist_ok=True)
    path = RESULTS / (f"{name}_quick.json" if quick else f"{name}.json")
    path.write_text(json.dumps(data, indent=2) + "\n")
    return path

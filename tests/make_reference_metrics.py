"""Regenerate tests/reference/paper_metrics.json (run by hand after a deliberate change of the model).

    python tests/make_reference_metrics.py

The test that reads the file (test_presets.py) states the tolerance; a change of these numbers
must be explained in the commit that regenerates them.
"""

import json
from pathlib import Path

import fuzzyftc
from fuzzyftc.metrics import to_json_ready

if __name__ == "__main__":
    out = {name: fuzzyftc.simulate(fuzzyftc.load_scenario(name)).metrics() for name in
           ("paper-case1", "paper-case2", "paper-case3")}
    path = Path(__file__).parent / "reference" / "paper_metrics.json"
    path.write_text(json.dumps(to_json_ready(out), indent=2) + "\n")
    print(f"wrote {path}")

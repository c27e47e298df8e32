"""All benchmarks, side by side in one run: single run against the baselines, batch throughput and
memory, cost growth, the controller kinds. Results go to benchmarks/results/*.json; docs/performance.md discusses them.

    python benchmarks/run_all.py [--quick]
"""

import platform
import sys
from pathlib import Path

sys.path.insert(0, str(Path(__file__).parent))

import batch_throughput  # noqa: E402
import controllers  # noqa: E402
import campaign_throughput  # noqa: E402
import cost_growth  # noqa: E402
import single_run  # noqa: E402

if __name__ == "__main__":
    quick = "--quick" in sys.argv
    print(f"machine: {platform.machine()}, {platform.processor() or 'cpu'}, python {platform.python_version()}\n")
    print("== single run of paper-case3 ==")
    single_run.main(quick)
    print("\n== batch throughput and peak memory ==")
    batch_throughput.main(quick)
    print("\n== cost growth ==")
    cost_growth.main(quick)
    print("\n== controllers, and daffttc against the loop before controllers were components ==")
    controllers.main(quick)
    print("\n== campaign throughput against simulate_batch, and its memory ==")
    campaign_throughput.main(quick)

"""Wall time of `spraypath experiment table4` (the paper's Table 4: 40 maps x 2 planners), serial and pooled.

Peer: the paper's own MATLAB runs, whose Table 4 search times add up to about 400 s
(sum over sizes of (traditional + adaptive) mean time x 10 maps). Prints the median of REPEATS
runs of the whole command (Python start-up, imports, sweep, report and plots) and of the sweep alone.

    .venv/bin/python benchmarks/bench_experiment_table4.py [REPEATS]
"""

from __future__ import annotations

import re
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

REPO = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(REPO))

from spraypath.core.experiments.paper_tables import TABLE4  # noqa: E402

PAPER_TOTAL_S = sum(r.time_s.mean for r in TABLE4) * 10


def run(extra: list[str]) -> tuple[float, float]:
    with tempfile.TemporaryDirectory() as d:
        cmd = [sys.executable, "-m", "spraypath.studio", "experiment", "table4", "--out", d, "--no-progress", *extra]
        t0 = time.perf_counter()
        out = subprocess.run(cmd, cwd=REPO, capture_output=True, text=True, check=True).stdout
        total = time.perf_counter() - t0
    sweep = float(re.search(r" in ([0-9.]+) s; wrote", out).group(1))
    return total, sweep


def main() -> None:
    repeats = int(sys.argv[1]) if len(sys.argv) > 1 else 3
    print(f"paper (MATLAB 2024b, i5-8300H): Table 4 search times add up to {PAPER_TOTAL_S:.0f} s")
    for label, extra in (("serial (--workers 1)", []), ("--workers 2", ["--workers", "2"]),
                         ("--scheduler local:2", ["--scheduler", "local:2"])):
        runs = [run(extra) for _ in range(repeats if "scheduler" not in label else 1)]
        tot = statistics.median(r[0] for r in runs)
        sw = statistics.median(r[1] for r in runs)
        print(f"{label:24s} command {tot:6.2f} s   sweep {sw:6.2f} s   paper/command = {PAPER_TOTAL_S / tot:6.0f}x"
              f"   ({len(runs)} run{'s' if len(runs) > 1 else ''})")


if __name__ == "__main__":
    main()

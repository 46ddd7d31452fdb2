"""Plan on a random map: traditional A* against adaptive A*, as in the paper's Table 4.

Generates the paper's 200 x 200 random map with 10% obstacles (seed 1), plans from (3, 3) to
(195, 195) with every planner in ``core.PLANNERS`` (traditional A* cutting corners, as the paper's
baseline does), and prints path length, path nodes, expanded nodes, unsafe nodes and search
time side by side. Then it switches adaptive A*'s terms off one at a time to show what each
contributes. With ``--png FILE`` it also draws the two main paths (needs matplotlib).

Run: ``python examples/01_core/00_plan_random_map.py [--size 200] [--density 0.1] [--seed 1]``
"""

from __future__ import annotations

import argparse
import dataclasses

from spraypath import core
from spraypath.core.planners import AdaptiveAStarParams, AStarParams


def row(name: str, r: core.PlanResult) -> str:
    m = r.metrics
    if not r.success:
        return f"{name:<30} no path: {r.reason}"
    return (f"{name:<30} {m.length_cells:8.2f} {m.path_nodes:6d} {m.expanded:9d} {m.unsafe_nodes:7d} "
            f"{m.mean_turn_deg:7.1f} {m.time_s * 1e3:8.2f}")


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--size", type=int, default=200)
    ap.add_argument("--density", type=float, default=0.1)
    ap.add_argument("--seed", type=int, default=1)
    ap.add_argument("--png", help="draw traditional and adaptive paths to this PNG file")
    args = ap.parse_args()

    grid = core.random_map(args.size, args.density, seed=args.seed)
    start, goal = grid.meta["start"], grid.meta["goal"]
    print(f"{grid!r}\nstart {start} -> goal {goal}\n")
    print(f"{'planner':<30} {'length':>8} {'nodes':>6} {'expanded':>9} {'unsafe':>7} {'turn°':>7} {'ms':>8}")

    results = {}
    for name, fn in core.PLANNERS.items():
        params = AdaptiveAStarParams() if name == "adaptive" else AStarParams(corner_cutting=(name == "traditional"))
        results[name] = fn(grid, start, goal, params=params)
        label = "traditional (corner cut)" if name == "traditional" else name
        print(row(label, results[name]))

    print("\nadaptive A* with one term off:")
    for field in ("stage_weight", "heading_penalty", "adaptive_connectivity", "safety_filter"):
        params = dataclasses.replace(AdaptiveAStarParams(), **{field: False})
        print(row(f"  {field}=False", core.plan_adaptive_astar(grid, start, goal, params=params)))

    if args.png:
        import matplotlib

        matplotlib.use("Agg")
        import matplotlib.pyplot as plt

        fig, ax = plt.subplots(figsize=(7, 7))
        ax.imshow(grid.occupancy, cmap="gray_r", origin="lower")
        for name, colour in (("traditional", "tab:red"), ("adaptive", "tab:blue")):
            p = results[name].path_cells
            if len(p):
                ax.plot(p[:, 0], p[:, 1], color=colour, lw=1.5, label=name)
        ax.legend()
        fig.savefig(args.png, dpi=120, bbox_inches="tight")
        print(f"\nwrote {args.png}")


if __name__ == "__main__":
    main()

"""ROS 2 bags as studio downloads, GUI-free (the Export and Animate panels call these).

A bag is a rosbag2 *directory*; a browser downloads one file, so a bag comes either as a ``.zip``
of that directory (``unzip`` then ``ros2 bag play NAME``) or as its single ``.mcap`` file (Foxglove
opens it directly; ``ros2 bag play NAME.mcap`` plays it too). The bags are written by
:mod:`core.export_bag` (MCAP, ROS 2 Humble messages); nothing here formats a message itself.
"""

from __future__ import annotations

import io
import tempfile
import zipfile
from pathlib import Path
from typing import Any

import numpy as np

from .mapfiles import safe_stem

__all__ = ["plan_bag_file", "run_bag_file", "BAG_PACKINGS"]

BAG_PACKINGS = ("zip", "mcap")
"""How a bag is downloaded: the rosbag2 folder zipped, or its one ``.mcap`` file."""


def _pack(bag_dir: Path, packing: str) -> tuple[str, bytes]:
    name = bag_dir.name
    if packing == "mcap":
        return f"{name}.mcap", (bag_dir / f"{name}.mcap").read_bytes()
    buf = io.BytesIO()
    with zipfile.ZipFile(buf, "w", zipfile.ZIP_DEFLATED) as z:
        for f in sorted(bag_dir.iterdir()):
            z.write(f, arcname=f"{name}/{f.name}")
    return f"{name}.zip", buf.getvalue()


def _check(packing: str) -> None:
    if packing not in BAG_PACKINGS:
        raise ValueError(f"bag packing must be one of {', '.join(BAG_PACKINGS)}, got {packing!r}")


def plan_bag_file(outcome: Any, *, packing: str = "zip", stem: str | None = None) -> tuple[str, bytes]:
    """``(file name, bytes)`` of a plan bag (``/map``, ``/plan``, ``/plan_cells``) of a studio
    :class:`~studio.plan_service.PlanOutcome`; ValueError if there is no successful plan."""
    from spraypath.core.export_bag import write_plan_bag

    _check(packing)
    if outcome is None:
        raise ValueError("nothing planned yet: press Plan first")
    if not outcome.success:
        raise ValueError(f"the last plan failed ({outcome.reason}); there is no path to put in a bag")
    curve = outcome.path_m
    pr = outcome.pipeline
    cells = pr.final_path_cells if pr is not None else (outcome.result.path_cells if outcome.result is not None else None)
    stem = stem or f"{safe_stem(outcome.grid.name, 'spraypath')}-{safe_stem(outcome.planner, 'plan')}-bag"
    with tempfile.TemporaryDirectory(prefix="spraypath-bag-") as tmp:
        bag = Path(tmp) / stem
        write_plan_bag(bag, outcome.grid, curve_m=np.asarray(curve), cells=cells)
        return _pack(bag, packing)


def run_bag_file(run: Any, *, packing: str = "zip", stem: str | None = None) -> tuple[str, bytes]:
    """``(file name, bytes)`` of the bag of a computed animation run that has DWA tracking
    (:class:`~studio.anim.runs.AnimationRun` with ``tracking``); ValueError otherwise."""
    from spraypath.core.export_bag import write_track_bag

    _check(packing)
    tr = getattr(run, "tracking", None)
    if tr is None or tr.result is None:
        raise ValueError("this run has no DWA tracking to put in a bag: compute a 'DWA' or 'whole method' animation")
    stem = stem or f"{safe_stem(run.grid.name, 'spraypath')}-{safe_stem(run.kind, 'run')}-bag"
    with tempfile.TemporaryDirectory(prefix="spraypath-bag-") as tmp:
        bag = Path(tmp) / stem
        write_track_bag(bag, run.grid, tr)
        return _pack(bag, packing)

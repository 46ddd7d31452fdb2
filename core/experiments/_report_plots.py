"""The PNG plots of an experiment report (matplotlib, the optional extra ``plots``).

Part of :mod:`core.experiments.report`. Without matplotlib :func:`_plots` returns no files and a
note that says so; the rest of the report is written either way.
"""

from __future__ import annotations

from pathlib import Path
from typing import Sequence

import numpy as np

from ..io.atomic import atomic_open
from . import paper_tables as pt
from ._report_tables import _configs, _find, _variant_key
from .sweep import Record


def _savefig(fig, path: Path) -> None:
    """``fig`` as a PNG at ``path``, written atomically."""
    with atomic_open(path, "wb") as fh:
        fig.savefig(fh, format="png", dpi=110)


def _plots(out: Path, experiment: str, summary: Sequence[Record], ratio_rows: Sequence[Record]) -> tuple[list[str], str]:
    try:
        import matplotlib

        matplotlib.use("Agg")
        import matplotlib.pyplot as plt
    except ImportError:
        return [], "Plots skipped: matplotlib is not installed (pip install 'spraypath[plots]')."
    files = []
    if experiment in ("table4", "table5") and ratio_rows:
        xs = [f"{r['size']}" if experiment == "table4" else f"{float(r['density']):.0%}" for r in ratio_rows]
        metrics = [("path_nodes", "path nodes"), ("length_cells", "length"), ("unsafe_le1", "unsafe nodes (<= 1)")]
        if experiment == "table4":
            metrics.append(("time_s", "search time"))
        fig, axes = plt.subplots(1, len(metrics), figsize=(3.4 * len(metrics), 3.2), constrained_layout=True)
        for ax, (m, label) in zip(np.atleast_1d(axes), metrics):
            x = np.arange(len(xs))
            ours = [np.nan if r[m] is None else r[m] for r in ratio_rows]
            paper = [np.nan if r.get(f"paper_{m}") is None else r[f"paper_{m}"] for r in ratio_rows]
            ax.bar(x - 0.2, ours, 0.4, label="ours")
            ax.bar(x + 0.2, paper, 0.4, label="paper")
            ax.axhline(1.0, color="k", lw=0.8)
            ax.set_xticks(x, xs)
            ax.set_title(f"{label}: adaptive / traditional")
            ax.set_xlabel("map size" if experiment == "table4" else "obstacle rate")
        np.atleast_1d(axes)[0].legend(loc="lower left", fontsize=8, framealpha=0.9)
        _savefig(fig, out / "ratios.png")
        plt.close(fig)
        files.append("ratios.png")

        fig, axes = plt.subplots(1, 3, figsize=(11, 3.3), constrained_layout=True)
        for ax, (m, label) in zip(axes, metrics[:3]):
            for v, c in (("traditional", "C0"), ("adaptive", "C1")):
                ys, es, ps, pe = [], [], [], []
                for r in ratio_rows:
                    s = _find(summary, r["size"], float(r["density"]), v)
                    ys.append(s.get(f"{m}_mean") or np.nan)
                    es.append(s.get(f"{m}_std") or 0.0)
                    prow = (pt.table4_row(r["size"], v) if experiment == "table4" else pt.table5_row(float(r["density"]), v))
                    st = getattr(prow, m, None) if prow else None
                    ps.append(st.mean if st else np.nan)
                    pe.append(st.std if st else 0.0)
                x = np.arange(len(xs))
                ax.errorbar(x - 0.05, ys, es, fmt="o-", color=c, label=f"{v} (ours)", capsize=3)
                ax.errorbar(x + 0.05, ps, pe, fmt="s--", color=c, alpha=0.6, label=f"{v} (paper)", capsize=3)
            ax.set_xticks(np.arange(len(xs)), xs)
            ax.set_title(label)
        axes[0].legend(fontsize=7)
        _savefig(fig, out / "metrics.png")
        plt.close(fig)
        files.append("metrics.png")
    elif experiment == "pipeline" and summary:
        present = [m for m in ("unsafe_before", "unsafe_after", "min_clearance_after_cells", "length_cells")
                   if any(r.get(f"{m}_mean") is not None for r in summary)]
        if present:
            variants = sorted(dict.fromkeys(r["variant"] for r in summary if not r["variant"].endswith("+dwa")),
                              key=_variant_key)
            cfgs = _configs(summary)
            fig, axes = plt.subplots(1, len(present), figsize=(3.6 * len(present), 3.4), constrained_layout=True)
            for ax, m in zip(np.atleast_1d(axes), present):
                x = np.arange(len(cfgs))
                w = 0.8 / max(1, len(variants))
                for i, v in enumerate(variants):
                    ys = [(_find(summary, s, d, v).get(f"{m}_mean") or np.nan) for s, d in cfgs]
                    ax.bar(x + (i - (len(variants) - 1) / 2) * w, ys, w, label=v)
                ax.set_xticks(x, [f"{s}" for s, _ in cfgs])
                ax.set_title(m.replace("_", " "))
            np.atleast_1d(axes)[0].legend(fontsize=7)
            _savefig(fig, out / "pipeline.png")
            plt.close(fig)
            files.append("pipeline.png")
    return files, ""

"""GUI panels: one module per panel, each a tab of the control panel (or part of one).

A panel module exposes::

    TAB = "Plan"        # the tab it lives in (created on first use, in TAB_ORDER order)
    ORDER = 10          # position among the panels of that tab
    def build(session) -> object   # add inputs with session.gui (already inside the tab)

``build`` runs once per browser tab, inside the tab's container, and returns its handle object:
a frozen dataclass of typed viser handles (``MapHandles``, ``PlanHandles``, ``ViewHandles``,
``ExportHandles``) or the panel's own class (``AnimatePanel``, ``ComparePanel``, ``SprayPanel``);
the app keeps it alive in ``session.extras["panels"][module name]``. Panels reach
everything through the session: ``session.gui`` (viser GuiApi), ``session.layer`` (the scene
layer), ``session.worker`` (planning), ``session.client`` (viser client: notifications,
downloads), ``session.app``. They change state only through session methods and react to
session events, so undo/redo, autosave and re-plan-on-edit hold for them too.

Discovery is by module: dropping ``studio/panels/animate.py`` with ``TAB = "Animate"`` fills the
Animate tab without editing any other file. Tabs named in :data:`TAB_ORDER` always exist; an
empty one shows :data:`PLACEHOLDERS` text.
"""

from __future__ import annotations

import importlib
import pkgutil
import traceback
from types import ModuleType
from typing import TYPE_CHECKING

from viser import Icon

if TYPE_CHECKING:
    from viser import IconName, SceneApi

    from ..session import Session

TAB_ORDER = ("Map", "Plan", "View", "Export", "Animate", "Compare", "Spray")
"""Tabs in display order (others a panel names are appended)."""

TAB_ICONS: dict[str, IconName] = {"Map": Icon.MAP, "Plan": Icon.ROUTE, "View": Icon.EYE, "Export": Icon.DOWNLOAD,
                                  "Animate": Icon.PLAYER_PLAY, "Compare": Icon.CHART_BAR, "Spray": Icon.SPRAY,
                                  "Scan": Icon.CUBE}

PLACEHOLDERS = {
    "Animate": "Animations of the search (A* expansion, Q-learning episodes, DWA driving) appear here.",
    "Compare": "Side-by-side comparison of planners appears here.",
    "Spray": "Spray coverage of the planned path appears here.",
}


BUILTIN = frozenset({"map", "plan", "view", "export", "animate", "compare", "spray", "scan"})
"""spraypath's own panel modules: an import error in one of them is a bug and propagates."""


def scene_of(session: Session) -> SceneApi:
    """Where a panel draws: its scene layer's scene, else the tab's own (``session.client.scene``)."""
    if session.layer is not None:
        return session.layer.scene
    assert session.client is not None, "panels are built for a live tab (session.client set)"
    return session.client.scene


def discover() -> list[tuple[str, int, str, ModuleType]]:
    """``(tab, order, module name, module)`` of every panel module, sorted for display. An added
    module that fails to import is reported and skipped; one of :data:`BUILTIN` raises."""
    out = []
    for info in pkgutil.iter_modules(__path__):
        if info.name.startswith("_"):
            continue
        try:
            mod = importlib.import_module(f"{__name__}.{info.name}")
        except Exception:  # a broken extension must not take the studio down; our own must not hide
            if info.name in BUILTIN:
                raise
            traceback.print_exc()
            continue
        if not hasattr(mod, "build"):
            continue
        tab = str(getattr(mod, "TAB", info.name.capitalize()))
        out.append((tab, int(getattr(mod, "ORDER", 50)), info.name, mod))
    rank = {t: i for i, t in enumerate(TAB_ORDER)}
    out.sort(key=lambda t: (rank.get(t[0], len(rank)), t[0], t[1], t[2]))
    return out

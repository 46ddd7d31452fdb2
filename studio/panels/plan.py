"""Plan tab: planner choice, the robot (footprint radius, margin, safety profile, unknown space),
every parameter of every stage (generated from core's params dataclasses, with the paper's
defaults and units), re-plan on edit, and the metrics table (how safe first, in metres)."""

from __future__ import annotations

import functools
import html
from dataclasses import dataclass
from typing import TYPE_CHECKING, Any, Callable, Mapping

from ..params_gui import ParamsForm, field_hints
from ..plan_service import metrics_rows, planner_choices

if TYPE_CHECKING:
    from viser import GuiButtonHandle, GuiCheckboxHandle, GuiDropdownHandle, GuiFolderHandle, GuiHtmlHandle, GuiMarkdownHandle, GuiNumberHandle

ROBOT_FIELDS = ("radius_m", "margin_m")
"""The :class:`core.robot.RobotParams` fields the Robot section edits (the rest keep defaults)."""
SAFETY_FIELDS = ("profile", "unknown")
"""The :class:`core.safety.profile.SafetyParams` fields the Robot section edits."""
PIPELINE_SKIP = ("robot", "safety")
"""PipelineParams fields the Robot section owns (not repeated in the pipeline's form)."""

TAB = "Plan"
ORDER = 10


def metrics_html(outcome: Any) -> str:
    """The metrics table of a :class:`studio.plan_service.PlanOutcome` as HTML."""
    if outcome is None:
        return '<div style="font-size:0.85em;opacity:0.7">No plan yet: press <b>Plan</b>.</div>'
    rows = metrics_rows(outcome)
    ok = outcome.success
    head = (
        f'<div style="font-weight:600;margin-bottom:4px;color:{"#2b8a3e" if ok else "#c92a2a"}">'
        f'{"Path found" if ok else "No path"}</div>'
    )
    body = "".join(
        f'<tr><td style="padding:1px 8px 1px 0;opacity:0.75;white-space:nowrap">{html.escape(k)}</td>'
        f'<td style="padding:1px 0;font-variant-numeric:tabular-nums">{html.escape(v)}</td></tr>'
        for k, v in rows
    )
    return f'<div style="font-size:0.85em">{head}<table style="border-collapse:collapse;width:100%">{body}</table></div>'


def _mode_choices() -> dict[str, tuple]:
    """The pipeline's ``mode`` is a string naming one of its ablations: offer them as a dropdown."""
    from spraypath.core.safety.pipeline import MODES

    return {"mode": tuple(MODES)}


@dataclass(frozen=True)
class PlanHandles:
    """The Plan tab's inputs."""

    planner: GuiDropdownHandle
    """Planner dropdown (labels of :func:`studio.plan_service.planner_choices`)."""
    auto: GuiCheckboxHandle
    """Re-plan after every edit."""
    metrics: GuiHtmlHandle
    """The last plan's metrics table."""
    error: GuiMarkdownHandle
    """The invalid-parameter / invalid-robot message (hidden when all is well)."""
    radius_m: GuiNumberHandle
    """The robot's footprint radius [m]."""
    margin_m: GuiNumberHandle
    """The safety margin on top of the radius [m]."""
    profile: GuiDropdownHandle
    """Safety profile (``robot`` | ``paper``)."""
    unknown: GuiDropdownHandle
    """How unknown space is read."""
    robot_changed: Callable[..., None]
    """Re-read the Robot section (what an edit of any of its inputs calls)."""
    forms: Mapping[str, tuple[GuiFolderHandle, ParamsForm, type]]
    """Params class name -> (its folder, its form, the class)."""
    resets: Mapping[str, GuiButtonHandle]
    """Params class name -> its *Reset to paper defaults* button."""


def _robot_section(session: Any, err: Any) -> dict[str, Any]:
    """The Robot folder: the footprint every plan of this tab is made for, and the safety profile.
    An edit re-plans (with re-plan on edit on); a bad value shows the core's message."""
    from dataclasses import replace

    from spraypath.core.robot import RobotParams
    from spraypath.core.safety.profile import SAFETY_PROFILES, UNKNOWN_POLICIES, SafetyParams

    gui = session.gui
    h: dict[str, Any] = {}
    rdoc, sdoc = field_hints(RobotParams), field_hints(SafetyParams)
    robot, safety = session.robot, session.safety
    with gui.add_folder("Robot", expand_by_default=True):
        gui.add_markdown("<small>Every planner plans for this robot: in the <b>robot</b> profile it searches the "
                         "cells the footprint fits and calls a node unsafe below radius + margin [m]; "
                         "<b>paper</b> uses the paper's grid-cell definitions.</small>")
        h["radius_m"] = gui.add_number("radius_m [m]", robot.radius_m, min=0.01, max=50.0, step=0.05, hint=rdoc.get("radius_m"))
        h["margin_m"] = gui.add_number("margin_m [m]", robot.margin_m, min=0.0, max=50.0, step=0.05, hint=rdoc.get("margin_m"))
        h["profile"] = gui.add_dropdown("profile", tuple(SAFETY_PROFILES), initial_value=safety.profile, hint=sdoc.get("profile"))
        h["unknown"] = gui.add_dropdown("unknown", tuple(UNKNOWN_POLICIES), initial_value=safety.unknown, hint=sdoc.get("unknown"))

    def _changed(_e=None) -> None:
        try:
            for k in ROBOT_FIELDS:  # the server's check of what the browser sent
                v, lo, hi = float(h[k].value), getattr(h[k], "min", None), getattr(h[k], "max", None)
                if (lo is not None and v < lo) or (hi is not None and v > hi):
                    raise ValueError(f"{k} must be in [{lo:g}, {hi:g}] [m], got {v:g}")
            r = replace(session.robot, radius_m=float(h["radius_m"].value), margin_m=float(h["margin_m"].value))
            sp = SafetyParams(profile=str(h["profile"].value), unknown=str(h["unknown"].value))
        except (ValueError, TypeError) as exc:
            err.content = f"**Invalid robot setting:** {exc}"
            err.visible = True
            return
        err.visible = False
        if not session.set_robot(r, sp):
            return
        if session.workspace is not None:  # autosave the robot with the tab's other settings
            session.workspace.save(session)
        if session.auto_replan:
            session.request_plan()

    for k in ROBOT_FIELDS + SAFETY_FIELDS:
        h[k].on_update(_changed)
    h["robot_changed"] = _changed
    return h


def build(session: Any) -> PlanHandles:
    gui = session.gui
    choices = planner_choices()
    if session.planner not in choices and choices:
        session.planner = next(iter(choices))
    label_to_key = {c.label: k for k, c in choices.items()}
    h: dict[str, Any] = {}
    planner = gui.add_dropdown("Planner", [c.label for c in choices.values()],
                               initial_value=choices[session.planner].label if choices else None,
                               hint="Traditional A*, fixed 5/8/13/16 neighbourhoods, adaptive A*, or the fused pipeline.")
    h["planner"] = planner
    auto = gui.add_checkbox("Re-plan after every edit", session.auto_replan,
                            hint="Plan again whenever the map, start, goal or a parameter changes.")
    h["auto"] = auto

    @auto.on_update
    def _(_e) -> None:
        session.auto_replan = bool(auto.value)

    h["metrics"] = gui.add_html(metrics_html(session.plan))

    def _on_plan(outcome: Any) -> None:
        h["metrics"].content = metrics_html(outcome)

    session.on("plan", _on_plan)

    forms: dict[str, tuple[Any, ParamsForm, Any]] = {}
    resets: dict[str, Any] = {}
    err = gui.add_markdown("", visible=False)
    h["error"] = err
    h.update(_robot_section(session, err))

    def _store(cls_name: str) -> None:
        folder, form, _ = forms[cls_name]
        try:
            session.params[cls_name] = form.value()
        except (ValueError, TypeError) as exc:
            err.content = f"**Invalid parameter:** {exc}"
            err.visible = True
            return
        err.visible = False
        chosen = choices.get(session.planner)
        if session.auto_replan and chosen and chosen.params_cls is not None and chosen.params_cls.__name__ == cls_name:
            session.request_plan()

    seen: set[str] = set()
    for c in choices.values():
        cls = c.params_cls
        if cls is None or cls.__name__ in seen:
            continue
        seen.add(cls.__name__)
        users = ", ".join(k for k, cc in choices.items() if cc.params_cls is cls)
        folder = gui.add_folder(f"Parameters ({cls.__name__})", expand_by_default=True)
        with folder:
            gui.add_markdown(f"<small>Used by: {html.escape(users)}. Hover a field for its unit, range and source.</small>")
            name = cls.__name__
            skip = PIPELINE_SKIP if any(cc.is_pipeline and cc.params_cls is cls for cc in choices.values()) else ()
            form = ParamsForm(gui, cls, initial=session.params_for(cls), on_change=functools.partial(_store, name),
                              choices=_mode_choices(), skip=skip)
            reset = gui.add_button("Reset to paper defaults")

            def _reset(_e, f: ParamsForm = form, n: str = name) -> None:
                f.reset()
                _store(n)

            reset.on_click(_reset)
        forms[cls.__name__] = (folder, form, cls)
        resets[cls.__name__] = reset
    h["forms"] = forms

    def _show_forms() -> None:
        cur = choices.get(session.planner)
        for folder, _form, cls in forms.values():
            folder.visible = cur is not None and cur.params_cls is cls

    _show_forms()

    @planner.on_update
    def _(_e) -> None:
        session.planner = label_to_key[planner.value]
        _show_forms()
        if session.auto_replan:
            session.request_plan()

    return PlanHandles(resets=resets, **h)

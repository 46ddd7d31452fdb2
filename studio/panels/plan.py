"""Plan tab: planner choice, every parameter of every stage (generated from core's params
dataclasses, with the paper's defaults and units), re-plan on edit, and the metrics table."""

from __future__ import annotations

import html
from typing import Any

from ..params_gui import ParamsForm
from ..planning import metrics_rows, planner_choices

TAB = "Plan"
ORDER = 10


def metrics_html(outcome: Any) -> str:
    """The metrics table of a :class:`studio.planning.PlanOutcome` as HTML."""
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
    try:
        from core.safety.pipeline import MODES

        return {"mode": tuple(MODES)}
    except ImportError:
        return {}


def build(session: Any) -> dict[str, Any]:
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
    err = gui.add_markdown("", visible=False)
    h["error"] = err

    def _store(cls_name: str) -> None:
        folder, form, _ = forms[cls_name]
        try:
            session.params[cls_name] = form.value()
        except (ValueError, TypeError) as exc:
            err.content = f"**Invalid parameter:** {exc}"
            err.visible = True
            return
        err.visible = False
        if session.auto_replan and choices.get(session.planner) and choices[session.planner].params_cls.__name__ == cls_name:
            session.request_plan()

    seen: set[str] = set()
    for key, c in choices.items():
        cls = c.params_cls
        if cls is None or cls.__name__ in seen:
            continue
        seen.add(cls.__name__)
        users = ", ".join(k for k, cc in choices.items() if cc.params_cls is cls)
        folder = gui.add_folder(f"Parameters ({cls.__name__})", expand_by_default=True)
        with folder:
            gui.add_markdown(f"<small>Used by: {html.escape(users)}. Hover a field for its unit, range and source.</small>")
            name = cls.__name__
            form = ParamsForm(gui, cls, initial=session.params_for(cls), on_change=lambda n=name: _store(n), choices=_mode_choices())
            reset = gui.add_button("Reset to paper defaults")
            reset.on_click(lambda _e, f=form, n=name: (f.reset(), _store(n)))
        forms[cls.__name__] = (folder, form, cls)
        h[f"reset:{cls.__name__}"] = reset
    h["forms"] = forms

    def _show_forms() -> None:
        cur = choices.get(session.planner)
        for name, (folder, _form, cls) in forms.items():
            folder.visible = cur is not None and cur.params_cls is cls

    _show_forms()

    @planner.on_update
    def _(_e) -> None:
        session.planner = label_to_key[planner.value]
        _show_forms()
        if session.auto_replan:
            session.request_plan()

    return h

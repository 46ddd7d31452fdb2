"""Animate tab: watch the fused method work step by step: the A* search, the Q-learning repair of
each unsafe segment, the B-spline, and the DWA tracking past a moving and an unknown obstacle.

Compute runs the core off the event loop (a :class:`studio.anim.player.BackgroundTask`, with a
progress bar and Cancel); the frames come from the core's traces (:mod:`studio.anim.frames`) and are
drawn by updating a fixed set of nodes (:mod:`studio.anim.draw`). Play, pause, step, speed and a
frame slider drive a :class:`studio.anim.player.Player` ticked by a :class:`studio.anim.player.Ticker`
thread. Plots (viser uPlot): the Q-learning learning curve and the DWA's v and omega over time,
the part already played drawn bold up to the current frame. The whole run exports as a
standalone HTML page or a ``.viser`` recording (:mod:`studio.anim.recording`).

Session state lives in ``session.extras["animate"]`` (the :class:`AnimatePanel`).
"""

from __future__ import annotations

import html
import threading
import time
import traceback
from typing import TYPE_CHECKING

import numpy as np
from viser import Icon

from ..anim.player import SPEEDS, BackgroundTask, Player, Ticker
from ..anim.player import md_escape as _md
from ..anim.draw import ANIM_ROOT, SceneHider, make_drawer
from ..anim.frames import AStarFrames, BSplineFrames, DwaFrame, DwaFrames, QFrame, QLearningFrames, SequenceFrames
from ..mapfiles import safe_stem
from . import scene_of
from ..anim.draw import layer_z
from ..anim.runs import CONDITION_LABELS, KINDS, AnimationRun, compute, condition_key

if TYPE_CHECKING:
    from viser import (GuiButtonGroupHandle, GuiButtonHandle, GuiCheckboxHandle, GuiDropdownHandle, GuiEvent, GuiHtmlHandle,
                       GuiMarkdownHandle, GuiNumberHandle, GuiSliderHandle, GuiUplotHandle, PointCloudHandle)
    from viser._gui_handles import GuiProgressBarHandle

    from spraypath.core.control.simulate import Event

    from ..anim.draw import Drawer
    from ..anim.frames import Frames, StageFrame, StageFrames
    from ..plan_service import PlanOutcome
    from ..session import MapState, Session

TAB = "Animate"
ORDER = 10

_PROCESS_CELLS = 1_000_000
"""Maps at least this big compute in a child process, so Cancel really stops the work."""


def frames_for(run: AnimationRun) -> Frames | None:
    """The frame builder of a computed run (None if there is nothing to animate)."""
    pr = run.pipeline
    tr = run.tracking
    parts: list[tuple[str, StageFrames | None]] = []
    if run.kind in ("astar",) and run.plan is not None:
        return AStarFrames(run.plan)
    if run.kind == "qlearning" and pr is not None and pr.repair is not None:
        return QLearningFrames(pr.repair)
    if run.kind == "bspline" and pr is not None and pr.smooth is not None:
        return BSplineFrames(pr.smooth)
    if run.kind == "dwa" and tr is not None and tr.result is not None:
        return DwaFrames(tr.result, scenario=tr.scenario)
    if run.kind == "method" and pr is not None and pr.success:
        parts.append(("1. Adaptive A* search", AStarFrames(pr.plan)))
        if pr.repair is not None and pr.repair.repairs:
            parts.append(("2. Q-learning repair of the unsafe segments", QLearningFrames(pr.repair)))
        if pr.smooth is not None:
            parts.append(("3. B-spline smoothing", BSplineFrames(pr.smooth)))
        if tr is not None and tr.result is not None:
            parts.append(("4. DWA tracking", DwaFrames(tr.result, scenario=tr.scenario)))
        return SequenceFrames(parts)
    return None


def _part(frames: Frames, n: int) -> tuple[StageFrames, StageFrame, str]:
    """``(builder, local frame record, stage label)`` of global frame ``n``."""
    if isinstance(frames, SequenceFrames):
        i, k = frames.locate(n)
        p = frames.parts[i]
        return p.frames, p.frames.frame(k), p.label
    return frames, frames.frame(n), frames.label


class AnimateHandles:
    """The Animate tab's inputs (typed viser handles). Set once, by :meth:`AnimatePanel._build`."""

    kind: GuiDropdownHandle
    seed: GuiNumberHandle
    condition: GuiDropdownHandle
    latency: GuiCheckboxHandle
    placed: GuiCheckboxHandle
    policy: GuiCheckboxHandle
    maxq: GuiCheckboxHandle
    hide_plan: GuiCheckboxHandle
    follow: GuiCheckboxHandle
    progress: GuiProgressBarHandle
    status: GuiMarkdownHandle
    play: GuiButtonHandle
    steps: GuiButtonGroupHandle
    speed: GuiDropdownHandle
    frame: GuiSliderHandle
    caption: GuiHtmlHandle
    events: GuiHtmlHandle
    rec_html: GuiButtonHandle
    rec_viser: GuiButtonHandle
    rec_bag: GuiButtonHandle
    rec_mcap: GuiButtonHandle
    actions: GuiButtonGroupHandle


class AnimatePanel:
    """The Animate tab of one browser tab (one session)."""

    def __init__(self, session: Session) -> None:
        self.session = session
        gui = session.gui
        assert gui is not None, "panels are built for a live tab (session.gui set)"
        self.gui = gui
        self.scene = scene_of(session)
        self.lock = threading.RLock()
        self.player = Player(fps=20.0)
        self.ticker: Ticker | None = None
        self.task: BackgroundTask | None = None
        self.run: AnimationRun | None = None
        self.frames: Frames | None = None
        self.drawer: Drawer | None = None
        self.hider = SceneHider(self.scene)
        self.plots: dict[str, GuiUplotHandle] = {}
        self._belief: PointCloudHandle | None = None
        self._plot_t = 0.0
        self._plot_period_s = 0.5
        self._gui_t = 0.0
        self._gui_period_s = 0.25
        self._closed = False
        self._build()
        self.player.on_frame(self._on_frame)
        self.player.on_state(self._on_play_state)
        session.on("plan", self._on_plan)
        session.on("state", self._on_state)
        session.extras.setdefault("cleanup", []).append(self.close)

    # ------------------------------------------------------------------ GUI
    def _build(self) -> None:
        gui = self.gui
        h = AnimateHandles()
        self.h = h
        gui.add_markdown(
            "Watch the method work **step by step** on the current map: choose what to animate, press "
            "**Compute**, then play, pause, step or drag the frame slider.")
        h.kind = gui.add_dropdown("Animation", tuple(KINDS.values()), initial_value=KINDS["method"],
                                     hint="What to animate. 'Whole fused method' plays A*, Q-learning, B-spline and DWA one after another.")
        with gui.add_folder("Options", expand_by_default=False):
            h.seed = gui.add_number("Scenario seed", 0, min=0, max=2**31 - 1, step=1,
                                       hint="Seed that places the Sec 4.4 moving and unknown obstacles on the path (DWA).")
            h.condition = gui.add_dropdown(
                "Disturbance", tuple(CONDITION_LABELS.values()), initial_value=CONDITION_LABELS["nominal"],
                hint="DWA tracking under one of the robustness conditions: noisy pose (the cloud of "
                     "believed positions is drawn), range noise, turning deviation, actuation delay, wheel slip, "
                     "pedestrians who do not yield, small obstacles missing from the map.")
            h.latency = gui.add_checkbox("DWA with every coping strategy", False,
                                            hint="The robustness sweep's 'all' variant: the safety filter, the actuation "
                                                 "delay compensated (DwaParams.latency_steps), the speed-change penalty, "
                                                 "and re-plans with beta and the lowered heuristic weight.")
            h.placed = gui.add_checkbox("Use my placed obstacles", True,
                                           hint="If you placed moving / unknown obstacles (Map tab), the DWA meets those instead of the Sec 4.4 ones.")
            h.policy = gui.add_checkbox("Policy arrows (coloured by max-Q)", True,
                                           hint="Q-learning result frames: the greedy action in every window cell.")
            h.maxq = gui.add_checkbox("Max-Q heatmap", False, hint="Q-learning result frames: max over actions of Q per window cell.")
            h.hide_plan = gui.add_checkbox("Hide the planned paths while animating", True)
            h.follow = gui.add_checkbox("Camera follows the action", True,
                                           hint="Zoom onto each Q-learning window and follow the robot while it drives; "
                                                "the whole map for the A* search and the B-spline.")
        row = gui.add_button_group("", ("Compute", "Cancel", "Clear"))
        h.actions = row
        h.progress = gui.add_progress_bar(0.0, animated=True, visible=False, color="orange")
        h.status = gui.add_markdown("_Nothing computed yet._")
        h.play = gui.add_button("Play", icon=Icon.PLAYER_PLAY, disabled=True, color="orange")
        h.steps = gui.add_button_group("", ("|<", "<", ">", ">|"))
        h.speed = gui.add_dropdown("Speed", tuple(f"{s:g}x" for s in SPEEDS), initial_value="1x")
        h.frame = gui.add_slider("Frame", min=0, max=1, step=1, initial_value=0, disabled=True)
        h.caption = gui.add_html("")
        self._make_plots()
        h.events = gui.add_html("")
        with gui.add_folder("Export this run", expand_by_default=False):
            gui.add_markdown("<small>The map, paths and the animation in time, for viewing without the server.</small>")
            h.rec_html = gui.add_button("Run as standalone HTML (plays offline)", icon=Icon.DOWNLOAD)
            h.rec_viser = gui.add_button("Run as .viser recording", icon=Icon.DOWNLOAD)
            h.rec_bag = gui.add_button("Run as ROS 2 bag (.zip folder)", icon=Icon.DOWNLOAD,
                                          hint="DWA runs: /map, /plan, /odom, /tf, /cmd_vel, /obstacles (ros2 bag play, Foxglove)")
            h.rec_mcap = gui.add_button("Run as ROS 2 bag (.mcap file)", icon=Icon.DOWNLOAD)

        @row.on_click
        def _(e: GuiEvent[GuiButtonGroupHandle]) -> None:
            v = e.target.value
            if v == "Compute":
                self.start_compute()
            elif v == "Cancel":
                self.cancel()
            elif v == "Clear":
                self.clear()

        @h.play.on_click
        def _(_e: GuiEvent[GuiButtonHandle]) -> None:
            self.toggle_play()

        @h.steps.on_click
        def _(e: GuiEvent[GuiButtonGroupHandle]) -> None:
            v = e.target.value
            if v == "|<":
                self.player.pause()
                self.player.seek(0)
            elif v == "<":
                self.player.step(-1)
            elif v == ">":
                self.player.step(1)
            elif v == ">|":
                self.player.pause()
                self.player.seek(self.player.n_frames - 1)

        @h.speed.on_update
        def _(_e: GuiEvent[GuiDropdownHandle[str]]) -> None:
            self.player.set_speed(float(h.speed.value.rstrip("x")))

        @h.frame.on_update
        def _(e: GuiEvent[GuiSliderHandle[int]]) -> None:
            if e.client is None:  # our own update from _on_frame
                return
            self.player.seek(int(h.frame.value))

        for key in ("policy", "maxq"):
            getattr(h, key).on_update(lambda _e: self._options_changed())
        h.rec_html.on_click(lambda _e: self.export(html=True))
        h.rec_viser.on_click(lambda _e: self.export(html=False))
        h.rec_bag.on_click(lambda _e: self.export_bag(packing="zip"))
        h.rec_mcap.on_click(lambda _e: self.export_bag(packing="mcap"))

    def _options(self) -> dict[str, bool | float | None]:
        r = None
        if self.session.layer is not None and self.run is not None:
            try:
                r = float(self.session.layer.robot_radius_m(self.run.grid))
            except Exception:
                r = None
        return {"policy": bool(self.h.policy.value), "max_q": bool(self.h.maxq.value), "robot_radius_m": r}

    def _options_changed(self) -> None:
        d = self.drawer
        if d is not None and hasattr(d, "set_options"):
            d.set_options(policy=bool(self.h.policy.value), max_q=bool(self.h.maxq.value))

    def _kind(self) -> str:
        label = self.h.kind.value
        return next(k for k, v in KINDS.items() if v == label)

    # ------------------------------------------------------------------ compute
    def start_compute(self, kind: str | None = None) -> BackgroundTask | None:
        """Run the core for ``kind`` (default: the dropdown's) off the event loop."""
        s = self.session
        if kind is not None and kind in KINDS and self._kind() != kind:
            # show what is being computed
            self.h.kind.value = KINDS[kind]  # type: ignore[misc]  # viser's value setter is apart from its getter: mypy reads it read-only
        kind = kind or self._kind()
        with s.lock:
            st = s.state
            if st.start is None or st.goal is None:
                s.notify("Nothing to animate", "Place a start and a goal first.", "warning")
                return None
            grid, start, goal = st.grid, st.start, st.goal
            placed = tuple(st.obstacles) if self.h.placed.value else ()
            from ..plan_service import planner_choices

            choice = planner_choices().get(s.planner)
            planner_params = s.params_for(choice.params_cls if choice else None)
            from dataclasses import replace as _replace

            from spraypath.core.safety import PipelineParams

            # the Plan tab's Robot section owns the footprint and the safety profile
            robot, safety = s.robot, s.safety
            pipe = _replace(s.params_for(PipelineParams), robot=robot, safety=safety)
            plan_result = None
            out = s.plan
            if kind == "astar" and out is not None and out.result is not None and out.grid is grid and \
                    tuple(out.start) == tuple(start) and tuple(out.goal) == tuple(goal) and out.robot == robot:
                plan_result = out.result
        seed = int(self.h.seed.value)
        try:  # the dropdown's value comes from the tab: check it here
            condition = condition_key(self.h.condition.value)
        except ValueError as exc:
            s.notify("Unknown disturbance", str(exc), "warning")
            return None
        variant = "all" if bool(self.h.latency.value) else "baseline"
        self.cancel(quiet=True)
        self.clear()
        big = grid.width * grid.height >= _PROCESS_CELLS
        kw = dict(planner=s.planner if s.planner != "pipeline" else "adaptive",
                  planner_params=planner_params if s.planner != "pipeline" else None, pipeline=pipe, seed=seed,
                  placed=placed, plan_result=plan_result, condition=condition, variant=variant,
                  robot=robot, safety=safety)

        def job(task: BackgroundTask) -> AnimationRun:
            task.progress(0.0, f"Computing: {KINDS[kind]}")
            if big:
                from ..anim.runs import call_in_process

                return call_in_process(compute, kind, grid, start, goal, task=task, **kw)
            return compute(kind, grid, start, goal, task=task, **kw)

        h = self.h
        h.progress.value = 0.0  # type: ignore[misc]  # viser's value setter is apart from its getter: mypy reads it read-only
        h.progress.visible = True
        h.status.content = f"… Computing **{_md(KINDS[kind])}**"
        task = BackgroundTask(job, name=f"anim-{s.id}", on_progress=self._on_progress, on_done=self._on_done,
                              on_error=self._on_error, start=False)
        self.task = task
        task.start()
        self._start_elapsed_ticker(task)
        return task

    def _start_elapsed_ticker(self, task: BackgroundTask) -> None:
        def loop() -> None:
            while task.running and not self._closed:
                time.sleep(0.5)
                with self.lock:  # load() writes its status under the same lock, after the task is done
                    if task.status == "running" and self.task is task:
                        msg = task.last.message or "Computing"
                        self.h.status.content = f"… {_md(msg)} ({task.elapsed_s:.1f} s)"
        threading.Thread(target=loop, daemon=True, name="anim-elapsed").start()

    def _on_progress(self, fraction: float | None, message: str) -> None:
        p = self.h.progress
        p.value = 100.0 * (fraction if fraction is not None else 0.5)  # type: ignore[misc]  # viser's value setter is apart from its getter: mypy reads it read-only
        self.h.status.content = f"… {_md(message)}"

    def _on_error(self, exc: BaseException) -> None:
        self.h.progress.visible = False
        self.h.status.content = f"✖ {_md(str(exc))}"
        self.session.notify("Animation failed", str(exc), "error" if not isinstance(exc, ValueError) else "warning")

    def cancel(self, *, quiet: bool = False) -> bool:
        t = self.task
        if t is None or not t.cancel():
            if not quiet:
                self.session.notify("Nothing to cancel", "No animation is being computed.", "info")
            return False
        self.h.progress.visible = False
        self.h.status.content = "■ Cancelled"
        return True

    def _on_done(self, run: AnimationRun) -> None:
        self.h.progress.visible = False
        try:
            self.load(run)
        except Exception as exc:
            traceback.print_exc()
            self._on_error(exc)

    # ------------------------------------------------------------------ loading and drawing
    def load(self, run: AnimationRun, *, play: bool = True) -> Frames | None:
        """Show a computed run: build its frames and drawer, reset the player (and play)."""
        frames = frames_for(run)
        if frames is None or frames.n_frames == 0:
            why = "; ".join(run.notes) or "nothing to animate (no unsafe segment to repair, or no path)"
            self.h.status.content = f"✖ {_md(why)}"
            self.session.notify("Nothing to animate", why, "warning")
            return None
        with self.lock:
            self._drop_drawer()
            self.run = run
            self.frames = frames
            self.drawer = make_drawer(self.scene, run.grid, frames, ANIM_ROOT, **self._options())
            if self.h.hide_plan.value:
                self.hider.hide(self.drawer.hides())
            self._build_plots(frames)
        n = frames.n_frames
        fr = self.h.frame
        fr.max = max(1, n - 1)
        fr.disabled = n <= 1
        self.h.play.disabled = n <= 1
        self.player.set_fps(float(getattr(frames, "suggested_fps", 20.0)))
        with self.lock:
            self.h.status.content = (f"✔ **{_md(frames.label)}**: {n} frames, computed in {run.elapsed_s:.2f} s"
                                        + (f" · {_md('; '.join(run.notes))}" if run.notes else ""))
        self.player.load(n)
        if play and n > 1:
            self.play()
        return frames

    def _drop_belief(self) -> None:
        node = getattr(self, "_belief", None)
        if node is not None:
            try:
                node.remove()
            except Exception:
                pass
        self._belief = None

    def _draw_belief(self, builder: StageFrames, fr: StageFrame) -> None:
        """The noisy pose estimates around the current step, a cloud of where the robot believed it
        was (the last 2 s), drawn over the true pose (only under pose noise)."""
        est = getattr(getattr(builder, "track", None), "estimates", None)
        if est is None or not isinstance(builder, DwaFrames) or not isinstance(fr, DwaFrame) or self.run is None:
            return
        k = int(fr.step)
        pts = np.asarray(est[max(0, k - 20): k + 1, :2], dtype=np.float32)
        pts = pts[np.isfinite(pts).all(axis=1)]
        if not len(pts):
            return
        true = np.asarray(builder.traj[k, 1:3])
        if float(np.abs(pts - true).max()) < 1e-9:
            return  # no pose noise: the belief is the truth
        if len(pts) < 21:  # a fixed count, so an update never changes the buffers' shapes
            pts = np.vstack([np.repeat(pts[:1], 21 - len(pts), axis=0), pts])
        z = layer_z(self.run.grid, 4.0)
        p3 = np.column_stack([pts, np.full(len(pts), z, np.float32)]).astype(np.float32)
        age = np.linspace(0.35, 1.0, len(p3))[:, None]
        colors = (age * np.array([[255, 0, 200]]) + (1 - age) * np.array([[255, 255, 255]])).astype(np.uint8)
        size = float(max(0.04, 0.5 * self.run.grid.resolution))
        node = getattr(self, "_belief", None)
        if node is None:
            self._belief = self.scene.add_point_cloud(f"{ANIM_ROOT}/belief", p3, colors, point_size=size,
                                                      precision="float32", point_shape="circle")
        else:
            node.points = p3
            node.colors = colors

    def _drop_drawer(self) -> None:
        self._drop_belief()
        if self.drawer is not None:
            try:
                self.drawer.remove()
            except Exception:
                traceback.print_exc()
        self.drawer = None
        for p in self.plots.values():
            p.visible = False

    def clear(self) -> None:
        """Remove the animation from the scene and put the studio's paths back."""
        self.player.load(0)
        with self.lock:
            self._drop_drawer()
            self.run = None
            self.frames = None
            self.hider.restore()
        self.h.frame.disabled = True
        self.h.play.disabled = True
        self.h.caption.content = ""
        self.h.events.content = ""

    def _on_frame(self, n: int) -> None:
        with self.lock:
            if self.drawer is None or self.frames is None or n >= self.frames.n_frames:
                return
            self.drawer.show(n)
            frames = self.frames
        builder, fr, stage = _part(frames, n)
        with self.lock:
            self._draw_belief(builder, fr)
        fps = float(getattr(builder, "suggested_fps", 20.0))
        if abs(fps - self.player.fps) > 1e-9:  # each stage of the whole method plays at its own rate
            self.player.set_fps(fps)
        if self.h.follow.value:
            self._follow(builder, fr)
        # The scene changes every frame; the panel's texts and plots follow at a few Hz while playing
        # (each GUI update re-renders part of the page: at 30 Hz that would starve the browser).
        now = time.monotonic()
        playing = self.player.playing and n != frames.n_frames - 1
        if not playing or now - self._gui_t >= self._gui_period_s:
            self._gui_t = now
            self._refresh_texts(frames, n, builder, fr, stage)
        if not playing or now - self._plot_t >= self._plot_period_s:
            self._plot_t = now
            self._update_plots(builder, fr)

    def _refresh_texts(self, frames: Frames, n: int, builder: StageFrames, fr: StageFrame, stage: str) -> None:
        self.h.frame.value = n  # type: ignore[misc]  # viser's value setter is apart from its getter: mypy reads it read-only
        stale = self.run is not None and self.run.grid is not self.session.grid
        self.h.caption.content = (
            f'<div style="font-size:0.85em"><b>{html.escape(stage)}</b> &nbsp;<span style="opacity:0.6">frame {n + 1} / '
            f'{frames.n_frames}</span>{" &nbsp;<i>(map edited since)</i>" if stale else ""}<br>{html.escape(fr.caption)}</div>')
        if isinstance(fr, DwaFrame):  # the frames of a DwaFrames builder
            ev = _events_html(fr.events)
            if self.h.events.content != ev:
                self.h.events.content = ev
        elif self.h.events.content:
            self.h.events.content = ""

    def _follow(self, builder: StageFrames, fr: StageFrame) -> None:
        """Point this tab's camera at what the current frame is about (once per stage / segment,
        every ~0.1 s for the robot)."""
        cam = getattr(self.session.client, "camera", None)
        if cam is None or self.run is None:
            return
        g = self.run.grid
        if isinstance(fr, QFrame):  # a frame of a QLearningFrames builder, as DwaFrame is of DwaFrames
            key: tuple[str | int, ...] = ("q", id(builder), fr.segment)
        elif isinstance(fr, DwaFrame):
            key = ("dwa", id(builder), int(time.monotonic() / 0.1))
        else:
            key = ("map", id(builder))
        if key == getattr(self, "_cam_key", None):
            return
        self._cam_key = key
        try:
            if isinstance(fr, QFrame):
                x0, y0, x1, y1 = fr.window
                lo = np.array([x0, y0]) * g.resolution + np.asarray(g.origin)
                hi = np.array([x1 + 1, y1 + 1]) * g.resolution + np.asarray(g.origin)
                c = (lo + hi) / 2
                d = float(max(1.3 * np.max(hi - lo), 20 * g.resolution))
                look = np.array([c[0], c[1], 0.0])
                pos = look + d * np.array([0.0, -0.42, 0.91])  # steep (65 deg): the walls hide less of the window
            elif isinstance(fr, DwaFrame):
                x, y, yaw = fr.pose
                # a chase camera behind the robot; its heading follows the robot's smoothly while playing
                prev = getattr(self, "_cam_yaw", None)
                if prev is not None and self.player.playing:
                    dy = (yaw - prev + np.pi) % (2 * np.pi) - np.pi
                    yaw = prev + 0.2 * dy
                self._cam_yaw = yaw
                d = float(np.clip(0.18 * max(g.size_m), 4.0, 8.0))
                h = np.array([np.cos(yaw), np.sin(yaw)])
                look = np.array([x + 0.3 * d * h[0], y + 0.3 * d * h[1], 0.0])  # ahead: where obstacles come from
                pos = np.array([x - 0.55 * d * h[0], y - 0.55 * d * h[1], 0.62 * d])
            else:
                from ..scene.camera import frame_camera

                frame_camera(cam, g, "oblique")
                return
            cam.up_direction = (0.0, 0.0, 1.0)
            cam.position = tuple(float(v) for v in pos)  # viser: position moves look_at along; set look_at after
            cam.look_at = tuple(float(v) for v in look)
        except Exception:
            traceback.print_exc()

    def _on_play_state(self, playing: bool) -> None:
        b = self.h.play
        b.label = "Pause" if playing else "Play"
        b.icon = Icon.PLAYER_PAUSE if playing else Icon.PLAYER_PLAY
        frames = self.frames
        if not playing and frames is not None and self.player.n_frames:
            n = self.player.index
            builder, fr, stage = _part(frames, n)
            self._refresh_texts(frames, n, builder, fr, stage)
            self._update_plots(builder, fr)

    def play(self) -> None:
        if self.ticker is None or not self.ticker.alive:
            self.ticker = Ticker(self.player, name=f"anim-ticker-{self.session.id}")
        self.player.play()

    def toggle_play(self) -> None:
        if self.player.playing:
            self.player.pause()
        else:
            self.play()

    # ------------------------------------------------------------------ plots
    def _make_plots(self) -> None:
        """The two uPlot charts, made once inside the tab (hidden until an animation needs them).

        uPlot reads NaN as a number (it breaks the auto range), so nothing is NaN-padded: each
        chart holds the whole run, and the current frame is a cursor series on its own 0..1 scale
        that is 1 at the current sample and 0 elsewhere (a one-sample spike, i.e. a vertical line).
        """
        from viser import uplot

        gui = self.gui
        axis: uplot.Axis = {"stroke": "#888", "grid": {"stroke": "#8883", "width": 1}, "ticks": {"stroke": "#8885"}}
        x = np.arange(3, dtype=np.float64)
        z = np.zeros(3)
        cursor = uplot.Series(label="now", stroke="rgba(120,120,120,0.9)", width=1.5, scale="cur", points={"show": False})
        cur_scale: dict[str, uplot.Scale] = {"cur": {"auto": False, "range": (0.0, 1.0)}}
        no_axis: uplot.Axis = {"show": False, "scale": "cur"}
        self.plots["q"] = gui.add_uplot(
            (x, z, z),
            (uplot.Series(label="episode"),
             uplot.Series(label="return", stroke="rgb(230,110,0)", width=1.5, points={"show": False}),
             cursor),
            title="Learning curve: return per episode", scales={"x": {"time": False}, **cur_scale},
            axes=({**axis, "label": "episode"}, {**axis, "label": "return"}, no_axis),
            legend={"live": False}, aspect=1.5, visible=False)
        self.plots["dwa"] = gui.add_uplot(
            (x, z, z, z),
            (uplot.Series(label="t [s]"),
             uplot.Series(label="v [m/s]", stroke="rgb(40,120,255)", width=2, scale="v", points={"show": False}),
             uplot.Series(label="ω [rad/s]", stroke="rgb(230,60,150)", width=2, scale="w", points={"show": False}),
             cursor),
            title="Velocities over time", scales={"x": {"time": False}, "v": {"auto": True}, "w": {"auto": True}, **cur_scale},
            axes=({**axis, "label": "t [s]"}, {**axis, "label": "v [m/s]", "scale": "v"},
                  {**axis, "label": "ω [rad/s]", "scale": "w", "side": 1}, no_axis),
            legend={"live": False}, aspect=1.5, visible=False)

    def _build_plots(self, frames: Frames) -> None:
        for p in self.plots.values():
            p.visible = False

    @staticmethod
    def _cursor(n: int, i: int) -> np.ndarray:
        c = np.zeros(n)
        if 0 <= i < n:
            c[i] = 1.0
        return c

    def _update_plots(self, builder: StageFrames, fr: StageFrame) -> None:
        qp = self.plots.get("q")
        dp = self.plots.get("dwa")
        if qp is not None:
            qp.visible = isinstance(builder, QLearningFrames)
        if dp is not None:
            dp.visible = isinstance(builder, DwaFrames)
        if qp is not None and isinstance(fr, QFrame):
            ret = np.asarray(fr.repair.trace.returns, dtype=np.float64)
            if len(ret) < 2:
                ret = np.concatenate([ret, ret, [0.0, 0.0]])[:2]
            x = np.arange(1, len(ret) + 1, dtype=np.float64)
            qp.data = (x, ret, self._cursor(len(ret), len(fr.returns) - 1))
            title = f"Learning curve, segment {fr.segment + 1}/{fr.n_segments} (return per episode)"
            if qp.title != title:
                qp.title = title
        if dp is not None and isinstance(builder, DwaFrames) and isinstance(fr, DwaFrame):
            t, v, w = builder.velocity_series()
            dp.data = (t, v, w, self._cursor(len(t), fr.step))

    # ------------------------------------------------------------------ session events
    def _on_plan(self, outcome: PlanOutcome | None) -> None:
        # the studio redrew its paths: keep them hidden while an animation is shown
        if self.drawer is not None and self.h.hide_plan.value:
            self.hider.hide(self.drawer.hides())

    def _on_state(self, old: MapState, new: MapState, label: str) -> None:
        if self.drawer is not None and self.h.hide_plan.value:
            self.hider.hide(self.drawer.hides())

    # ------------------------------------------------------------------ export
    def export(self, *, html: bool) -> None:
        """Send the run (map, paths, animation in time) as a download."""
        s = self.session
        if self.frames is None or self.run is None:
            s.notify("Nothing to export", "Compute an animation first.", "warning")
            return
        frames, run = self.frames, self.run
        opts = self._options()

        def job(task: BackgroundTask) -> tuple[str, bytes]:
            from ..anim.recording import recording_bytes, recording_html

            stem = f"{safe_stem(run.grid.name, 'spraypath')}-{run.kind}"
            if html:
                return f"{stem}-run.html", recording_html(s, frames, grid=run.grid, options=opts).encode("utf-8")
            return f"{stem}-run.viser", recording_bytes(s, frames, grid=run.grid, options=opts)

        def done(out: tuple[str, bytes]) -> None:
            name, data = out
            if s.client is not None:
                s.client.send_file_download(name, data, save_immediately=True)
            self.h.status.content = f"✔ Exported {_md(name)} ({len(data) / 1e6:.1f} MB)"

        self.h.status.content = "… Recording the run"
        BackgroundTask(job, name=f"rec-{s.id}", on_done=done, on_error=self._on_error)

    def export_bag(self, *, packing: str) -> None:
        """Send the run's DWA tracking as a ROS 2 bag (:func:`studio.bagfiles.run_bag_file`)."""
        s = self.session
        run = self.run
        if run is None or getattr(run, "tracking", None) is None or run.tracking.result is None:
            s.notify("Nothing exported", "Compute a DWA or whole-method animation first: only those have a run to bag.",
                     "warning")
            return

        def job(task: BackgroundTask) -> tuple[str, bytes]:
            from ..bagfiles import run_bag_file

            return run_bag_file(run, packing=packing)

        def done(out: tuple[str, bytes]) -> None:
            name, data = out
            if s.client is not None:
                s.client.send_file_download(name, data, save_immediately=True)
            self.h.status.content = f"✔ Exported {_md(name)} ({len(data) / 1e6:.1f} MB)"

        self.h.status.content = "… Writing the run's bag"
        BackgroundTask(job, name=f"bag-{s.id}", on_done=done, on_error=self._on_error)

    # ------------------------------------------------------------------ lifecycle
    def close(self) -> None:
        self._closed = True
        if self.task is not None:
            self.task.cancel()
        if self.ticker is not None:
            self.ticker.cancel()





def _events_html(events: tuple[Event, ...]) -> str:
    if not events:
        return ""
    icon = {"sensed": "👁", "replan": "↻", "stuck": "⚠", "recovered": "✔", "collision": "✖", "goal": "⚑", "timeout": "⌛"}
    rows = "".join(
        f'<tr><td style="padding:0 6px 0 0;opacity:0.7;white-space:nowrap">{e.t_s:.1f} s</td>'
        f'<td style="padding:0 4px 0 0">{icon.get(e.kind, "•")}</td><td>{html.escape(e.kind)}'
        f'{": " + html.escape(e.detail) if e.detail else ""}</td></tr>'
        for e in events[-6:])
    more = f'<div style="opacity:0.6">… {len(events) - 6} earlier</div>' if len(events) > 6 else ""
    return f'<div style="font-size:0.8em"><b>Events</b>{more}<table>{rows}</table></div>'


def build(session: Session) -> AnimatePanel:
    panel = AnimatePanel(session)
    session.extras["animate"] = panel
    return panel

"""Playing an animation: a :class:`Player` (frames, play/pause/step/speed/scrub), the
:class:`Ticker` thread that drives it in real time, and :class:`BackgroundTask` for the long core
runs an animation needs (a big map's search, Q-learning, a tracking run).

Everything here is pure state logic, free of viser: the panels connect the GUI to a player and a
drawer to :meth:`Player.on_frame`. Tests drive the clock by hand with :meth:`Player.tick`, so
nothing here is tested by timing.

A player's clock: while playing, :meth:`Player.tick` turns elapsed wall time into frames,
``fps * speed`` frames per second. When drawing is slower than that, frames are skipped rather than
the animation falling behind (the speed stays what the user chose); :meth:`Player.step` and
:meth:`Player.seek` show any one frame exactly.
"""

from __future__ import annotations

import math
import threading
import time
import traceback
from dataclasses import dataclass
from typing import Any, Callable

__all__ = ["Player", "Ticker", "BackgroundTask", "TaskCancelled", "SPEEDS", "md_escape"]

SPEEDS = (0.25, 0.5, 1.0, 2.0, 4.0, 8.0, 16.0)
"""Speed factors the GUI offers (the player accepts any finite value > 0)."""


def md_escape(text: str) -> str:
    """Text for a GUI markdown element: HTML-escaped, and ``*`` / ``_`` kept literal ("A* search")."""
    import html

    return html.escape(str(text)).replace("*", "\\*").replace("_", "\\_")


class Player:
    """Which frame of an ``n_frames`` animation is shown, and whether it is playing.

    ``fps`` is the base rate [frames/s] at speed 1; ``speed`` multiplies it. At the last frame a
    playing player stops (or wraps to frame 0 with ``loop=True``). Listeners:
    ``on_frame(callback(index))`` after every change of the frame index and ``on_state(callback(
    playing))`` when play/pause changes. Thread-safe; callbacks run outside the lock.
    """

    def __init__(self, n_frames: int = 0, *, fps: float = 10.0, speed: float = 1.0, loop: bool = False) -> None:
        self._lock = threading.RLock()
        self._frame_cbs: list[Callable[[int], None]] = []
        self._state_cbs: list[Callable[[bool], None]] = []
        self._n = 0
        self._index = 0
        self._playing = False
        self._acc = 0.0
        self._fps = _positive("fps", fps)
        self._speed = _positive("speed", speed)
        self.loop = bool(loop)
        self.load(n_frames)

    # ------------------------------------------------------------------ listeners
    def on_frame(self, cb: Callable[[int], None]) -> Callable[[], None]:
        """Call ``cb(index)`` whenever the frame index changes; returns an unsubscribe function."""
        with self._lock:
            self._frame_cbs.append(cb)
        return lambda: self._off(self._frame_cbs, cb)

    def on_state(self, cb: Callable[[bool], None]) -> Callable[[], None]:
        """Call ``cb(playing)`` whenever play/pause changes."""
        with self._lock:
            self._state_cbs.append(cb)
        return lambda: self._off(self._state_cbs, cb)

    def _off(self, lst: list, cb: Callable) -> None:
        with self._lock:
            if cb in lst:
                lst.remove(cb)

    def _emit_frame(self, i: int) -> None:
        for cb in list(self._frame_cbs):
            try:
                cb(i)
            except Exception:  # a drawing bug must not stop the clock
                traceback.print_exc()

    def _emit_state(self, playing: bool) -> None:
        for cb in list(self._state_cbs):
            try:
                cb(playing)
            except Exception:
                traceback.print_exc()

    # ------------------------------------------------------------------ state
    @property
    def n_frames(self) -> int:
        return self._n

    @property
    def index(self) -> int:
        return self._index

    @property
    def playing(self) -> bool:
        return self._playing

    @property
    def speed(self) -> float:
        return self._speed

    @property
    def fps(self) -> float:
        return self._fps

    @property
    def at_end(self) -> bool:
        return self._n == 0 or self._index >= self._n - 1

    def load(self, n_frames: int, *, index: int = 0) -> None:
        """A new animation of ``n_frames`` frames (paused, at ``index``)."""
        if isinstance(n_frames, bool) or not isinstance(n_frames, int) or n_frames < 0:
            raise ValueError(f"n_frames must be an integer >= 0, got {n_frames!r}")
        with self._lock:
            was = self._playing
            self._n = n_frames
            self._playing = False
            self._acc = 0.0
            self._index = min(max(0, int(index)), max(0, n_frames - 1))
            i = self._index
        if was:
            self._emit_state(False)
        if n_frames:
            self._emit_frame(i)

    def set_speed(self, speed: float) -> None:
        """Playback speed factor (1 = ``fps`` frames per second). Must be finite and > 0."""
        with self._lock:
            self._speed = _positive("speed", speed)

    def set_fps(self, fps: float) -> None:
        with self._lock:
            self._fps = _positive("fps", fps)

    def play(self) -> bool:
        """Start playing (from frame 0 when at the end); False if there is nothing to play."""
        with self._lock:
            if self._n <= 1:
                return False
            restart = self._index >= self._n - 1 and not self.loop
            if restart:
                self._index = 0
            was = self._playing
            self._playing = True
            self._acc = 0.0
            i = self._index
        if restart:
            self._emit_frame(i)
        if not was:
            self._emit_state(True)
        return True

    def pause(self) -> None:
        with self._lock:
            was = self._playing
            self._playing = False
            self._acc = 0.0
        if was:
            self._emit_state(False)

    def toggle(self) -> bool:
        """Play if paused, pause if playing; returns the new ``playing``."""
        if self._playing:
            self.pause()
        else:
            self.play()
        return self._playing

    def seek(self, index: int) -> int:
        """Show frame ``index`` (clamped to the animation); keeps playing if it was."""
        with self._lock:
            if self._n == 0:
                return 0
            i = min(max(0, int(index)), self._n - 1)
            changed = i != self._index
            self._index = i
            self._acc = 0.0
        if changed:
            self._emit_frame(i)
        return i

    def step(self, delta: int = 1) -> int:
        """Pause and move ``delta`` frames (negative = back)."""
        self.pause()
        return self.seek(self._index + int(delta))

    def tick(self, dt_s: float) -> bool:
        """Advance the clock by ``dt_s`` seconds of wall time; True if the frame changed."""
        if not (isinstance(dt_s, (int, float)) and math.isfinite(dt_s)) or dt_s < 0:
            raise ValueError(f"dt_s must be a finite number >= 0 [s], got {dt_s!r}")
        stopped = False
        with self._lock:
            if not self._playing or self._n <= 1:
                return False
            self._acc += dt_s * self._fps * self._speed
            k = int(math.floor(self._acc + 1e-9))
            if k <= 0:
                return False
            self._acc -= k
            i = self._index + k
            if i >= self._n - 1:
                if self.loop:
                    i %= self._n
                else:
                    i = self._n - 1
                    self._playing = False
                    self._acc = 0.0
                    stopped = True
            changed = i != self._index
            self._index = i
        if changed:
            self._emit_frame(i)
        if stopped:
            self._emit_state(False)
        return changed


def _positive(name: str, v: Any) -> float:
    if isinstance(v, bool) or not isinstance(v, (int, float)) or not math.isfinite(v) or v <= 0:
        raise ValueError(f"{name} must be a finite number > 0, got {v!r}")
    return float(v)


class Ticker:
    """A daemon thread that ticks a :class:`Player` with real elapsed time while it plays.

    It sleeps on a condition while the player is paused (no busy loop), wakes on play, and ends on
    :meth:`cancel`. ``period_s`` is the tick period (the frame rate cap of the drawing).
    """

    def __init__(self, player: Player, *, period_s: float = 1 / 30, name: str = "anim-ticker") -> None:
        self.player = player
        self.period_s = _positive("period_s", period_s)
        self._cv = threading.Condition()
        self._stop = False
        self._off = player.on_state(self._wake)
        self._thread = threading.Thread(target=self._loop, name=name, daemon=True)
        self._thread.start()

    @property
    def alive(self) -> bool:
        return self._thread.is_alive()

    def _wake(self, _playing: bool) -> None:
        with self._cv:
            self._cv.notify_all()

    def cancel(self, timeout_s: float = 2.0) -> None:
        """Stop the thread (the player pauses)."""
        with self._cv:
            self._stop = True
            self._cv.notify_all()
        self._off()
        self.player.pause()
        if threading.current_thread() is not self._thread:
            self._thread.join(timeout_s)

    def _loop(self) -> None:
        last = time.monotonic()
        while True:
            with self._cv:
                while not self._stop and not self.player.playing:
                    self._cv.wait(1.0)
                    last = time.monotonic()
                if self._stop:
                    return
                self._cv.wait(self.period_s)
                if self._stop:
                    return
            now = time.monotonic()
            try:
                self.player.tick(max(0.0, now - last))
            except Exception:
                traceback.print_exc()
            last = now


class TaskCancelled(Exception):
    """Raised by :meth:`BackgroundTask.check` inside a task that was cancelled."""


@dataclass
class _Progress:
    fraction: float | None = None
    message: str = ""


class BackgroundTask:
    """Run ``fn(task)`` on a daemon thread, off viser's event loop, with progress and cancel.

    ``fn`` reports with ``task.progress(fraction, message)`` and may call ``task.check()`` between
    stages (it raises :class:`TaskCancelled` once cancelled). Core kernels cannot be interrupted
    midway, so a cancelled task's thread may run on to the end of its current core call; its
    result is then dropped and ``on_done`` is never called: the page is free at once.

    Callbacks (all optional, run on the task's thread): ``on_progress(fraction|None, message)``,
    ``on_done(result)``, ``on_error(exc)``, ``on_cancel()``.
    """

    def __init__(
        self,
        fn: Callable[["BackgroundTask"], Any],
        *,
        name: str = "task",
        on_progress: Callable[[float | None, str], None] | None = None,
        on_done: Callable[[Any], None] | None = None,
        on_error: Callable[[BaseException], None] | None = None,
        on_cancel: Callable[[], None] | None = None,
        start: bool = True,
    ) -> None:
        self.fn = fn
        self.name = name
        self.on_progress = on_progress
        self.on_done = on_done
        self.on_error = on_error
        self.on_cancel = on_cancel
        self._cancelled = threading.Event()
        self._finished = threading.Event()
        self._lock = threading.Lock()
        self.result: Any = None
        self.error: BaseException | None = None
        self.status = "pending"
        """``pending``, ``running``, ``done``, ``failed`` or ``cancelled``."""
        self.last = _Progress()
        self.started_s = time.monotonic()
        self._thread = threading.Thread(target=self._run, name=name, daemon=True)
        if start:
            self.start()

    def start(self) -> None:
        self.started_s = time.monotonic()
        self._thread.start()

    @property
    def cancelled(self) -> bool:
        return self._cancelled.is_set()

    @property
    def running(self) -> bool:
        return not self._finished.is_set() and self.status in ("pending", "running")

    @property
    def elapsed_s(self) -> float:
        return time.monotonic() - self.started_s

    def check(self) -> None:
        """Raise :class:`TaskCancelled` if the task was cancelled (call between stages)."""
        if self._cancelled.is_set():
            raise TaskCancelled(self.name)

    def progress(self, fraction: float | None, message: str = "") -> None:
        """Report progress (``fraction`` in [0, 1] or None when unknown); also a cancel point."""
        self.check()
        f = None if fraction is None else float(min(1.0, max(0.0, fraction)))
        self.last = _Progress(f, message)
        if self.on_progress is not None:
            self.on_progress(f, message)

    def cancel(self) -> bool:
        """Cancel; True if the task was still running (its result will be dropped)."""
        with self._lock:
            if self._finished.is_set() or self._cancelled.is_set() or self.status in ("done", "failed"):
                return False
            self._cancelled.set()
            self.status = "cancelled"
        if self.on_cancel is not None:
            try:
                self.on_cancel()
            except Exception:
                traceback.print_exc()
        return True

    def wait(self, timeout_s: float | None = None) -> bool:
        """Block until the task's thread ends (tests, scripts); True if it did."""
        return self._finished.wait(timeout_s)

    def _run(self) -> None:
        try:
            self._run_inner()
        finally:
            self._finished.set()

    def _run_inner(self) -> None:
        try:
            self.status = "running"
            out = self.fn(self)
        except TaskCancelled:
            return
        except BaseException as exc:  # report every failure to the page
            with self._lock:
                cancelled = self._cancelled.is_set()
                if not cancelled:
                    self.status, self.error = "failed", exc
            if not cancelled:
                traceback.print_exc()
                if self.on_error is not None:
                    self.on_error(exc)
            return
        with self._lock:
            cancelled = self._cancelled.is_set()
            if not cancelled:
                self.status, self.result = "done", out
        if not cancelled and self.on_done is not None:
            self.on_done(out)

"""The animation player's state logic (studio.anim.player): play, pause, step, seek, speed, loop,
cancel; the clock is driven by hand with Player.tick (no sleeps, no timing assertions)."""

from __future__ import annotations

import threading

import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from spraypath.studio.anim.player import BackgroundTask, Player, TaskCancelled, Ticker


class Log:
    def __init__(self, p: Player) -> None:
        self.frames: list[int] = []
        self.states: list[bool] = []
        p.on_frame(self.frames.append)
        p.on_state(self.states.append)


def test_load_shows_frame_zero_paused():
    p = Player()
    log = Log(p)
    p.load(5)
    assert (p.n_frames, p.index, p.playing) == (5, 0, False)
    assert log.frames == [0]
    p.load(0)
    assert p.n_frames == 0 and p.at_end and not p.play()


def test_tick_only_moves_while_playing_and_at_fps_times_speed():
    p = Player(10, fps=10.0)
    log = Log(p)
    assert not p.tick(1.0) and p.index == 0  # paused: the clock does nothing
    assert p.play() and p.playing and log.states == [True]
    assert not p.tick(0.05)  # half a frame
    assert p.tick(0.05) and p.index == 1  # the half frames add up
    p.set_speed(2.0)
    assert p.tick(0.1) and p.index == 3  # 2 frames at 2x
    p.set_speed(0.5)
    assert not p.tick(0.1) and p.tick(0.1) and p.index == 4
    assert log.frames == [1, 3, 4]


def test_play_stops_at_the_end_and_restarts_from_zero():
    p = Player(4, fps=10.0)
    log = Log(p)
    p.play()
    p.tick(10.0)  # far past the end
    assert p.index == 3 and not p.playing and p.at_end
    assert log.states == [True, False]
    assert p.play() and p.index == 0 and p.playing  # play at the end starts over


def test_loop_wraps_around():
    p = Player(4, fps=1.0, loop=True)
    p.play()
    p.tick(5.0)  # 0 + 5 frames = 5 -> wraps to 1
    assert p.index == 1 and p.playing


def test_pause_keeps_the_frame_and_drops_partial_time():
    p = Player(10, fps=10.0)
    p.play()
    p.tick(0.25)
    assert p.index == 2
    p.pause()
    assert not p.playing and p.index == 2
    p.play()
    assert not p.tick(0.05)  # the 0.05 s left over before the pause was dropped
    assert p.tick(0.05) and p.index == 3


def test_step_pauses_and_moves_by_delta_clamped():
    p = Player(5)
    p.play()
    assert p.step(2) == 2 and not p.playing
    assert p.step(-1) == 1
    assert p.step(-10) == 0
    assert p.step(100) == 4


def test_seek_clamps_keeps_playing_and_emits_only_on_change():
    p = Player(5)
    log = Log(p)
    p.play()
    assert p.seek(3) == 3 and p.playing
    assert p.seek(3) == 3
    assert p.seek(99) == 4 and p.seek(-5) == 0
    assert log.frames == [3, 4, 0]


def test_toggle():
    p = Player(3)
    assert p.toggle() is True and p.playing
    assert p.toggle() is False and not p.playing


@pytest.mark.parametrize("bad", [0, -1.0, float("nan"), float("inf"), True, "2"])
def test_speed_and_fps_validated(bad):
    p = Player(3)
    with pytest.raises(ValueError, match="speed"):
        p.set_speed(bad)
    with pytest.raises(ValueError, match="fps"):
        Player(3, fps=bad)


@pytest.mark.parametrize("bad", [-1, 1.5, True, None])
def test_load_validates_frame_count(bad):
    with pytest.raises(ValueError, match="n_frames"):
        Player().load(bad)


def test_tick_rejects_negative_or_nan_time():
    p = Player(3)
    p.play()
    for bad in (-0.1, float("nan")):
        with pytest.raises(ValueError, match="dt_s"):
            p.tick(bad)


def test_a_failing_listener_does_not_stop_the_clock():
    p = Player(5, fps=1.0)
    p.on_frame(lambda i: 1 / 0)
    seen = []
    p.on_frame(seen.append)
    p.play()
    assert p.tick(1.0) and seen[-1] == 1


@settings(max_examples=60, deadline=None)
@given(n=st.integers(1, 50), fps=st.floats(0.5, 60), speed=st.floats(0.25, 16), ticks=st.lists(st.floats(0, 2), max_size=30))
def test_index_is_the_clamped_floor_of_played_frames(n, fps, speed, ticks):
    """Property: without a pause, the frame shown is floor(sum(dt) * fps * speed), capped at the end."""
    p = Player(n, fps=fps, speed=speed)
    p.play()
    total = 0.0
    for dt in ticks:
        p.tick(dt)
        total += dt
    expect = min(n - 1, int(total * fps * speed + 1e-9)) if n > 1 else 0
    assert abs(p.index - expect) <= 1  # float rounding of the accumulated sum may move it by one
    assert p.playing == (n > 1 and p.index < n - 1)


# ------------------------------------------------------------------ ticker
def test_ticker_cancel_ends_its_thread_and_pauses():
    p = Player(1000, fps=1000.0)
    t = Ticker(p, period_s=0.001)
    moved = threading.Event()
    p.on_frame(lambda i: moved.set() if i > 0 else None)
    p.play()
    assert moved.wait(10.0)  # the thread drives the clock
    t.cancel()
    assert not t.alive and not p.playing
    i = p.index
    p.tick(0.0)
    assert p.index == i


# ------------------------------------------------------------------ background task
def test_task_done_calls_on_done_with_the_result():
    got = []
    t = BackgroundTask(lambda task: 41 + 1, on_done=got.append)
    assert t.wait(10)
    assert t.status == "done" and t.result == 42 and got == [42]


def test_task_cancel_drops_the_result():
    gate = threading.Event()
    release = threading.Event()
    got, cancelled = [], []

    def work(task):
        gate.set()
        release.wait(10)
        return "late"

    t = BackgroundTask(work, on_done=got.append, on_cancel=lambda: cancelled.append(True))
    assert gate.wait(10)
    assert t.cancel() and t.cancelled and t.status == "cancelled"
    assert not t.cancel()  # only once
    release.set()
    assert t.wait(10)
    assert got == [] and cancelled == [True] and t.result is None


def test_task_progress_is_a_cancel_point():
    step = threading.Event()
    go = threading.Event()
    reached = []

    def work(task):
        task.progress(0.1, "one")
        step.set()
        go.wait(10)
        task.progress(0.5, "two")  # raises TaskCancelled
        reached.append("after")
        return 1

    t = BackgroundTask(work)
    assert step.wait(10)
    t.cancel()
    go.set()
    assert t.wait(10)
    assert reached == [] and t.status == "cancelled" and t.last.message == "one"


def test_task_error_is_reported_not_raised():
    errs = []
    t = BackgroundTask(lambda task: (_ for _ in ()).throw(ValueError("bad map")), on_error=errs.append)
    assert t.wait(10)
    assert t.status == "failed" and isinstance(t.error, ValueError) and str(errs[0]) == "bad map"


def test_task_check_raises_once_cancelled():
    t = BackgroundTask(lambda task: None, start=False)
    t.cancel()
    with pytest.raises(TaskCancelled):
        t.check()


# ------------------------------------------------------------------ child process (big maps)
def test_call_in_process_returns_and_cancel_terminates_the_child():
    import math
    import time as _time

    from spraypath.studio.anim.runs import call_in_process

    t = BackgroundTask(lambda task: call_in_process(math.sqrt, 16.0, task=task))
    assert t.wait(60) and t.result == 4.0
    started = threading.Event()
    t2 = BackgroundTask(lambda task: (started.set(), call_in_process(_time.sleep, 120, task=task))[1])
    assert started.wait(10)
    t2.cancel()
    assert t2.wait(30)  # the child is terminated: far sooner than its 120 s sleep
    assert t2.status == "cancelled" and t2.result is None
    with pytest.raises(ValueError, match="math domain error"):
        call_in_process(math.sqrt, -1.0)


def test_md_escape_keeps_asterisks_literal():
    from spraypath.studio.anim.player import md_escape

    assert md_escape("A* search_1 <b>") == "A\\* search\\_1 &lt;b&gt;"

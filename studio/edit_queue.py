"""One ordered edit thread per tab that never holds the process open.

A tab's gestures (clicks, strokes, rectangle selects, undo) run one after another, off viser's event
loop, on the tab's own thread. :class:`concurrent.futures.ThreadPoolExecutor` would do that, but its
threads are joined when the interpreter exits: one edit that never returns (a bug, or hostile input
that found a slow path) would then keep the studio alive after SIGTERM until SIGKILL. The thread
here is a daemon: a stop (SIGTERM, Ctrl+C) saves the workspaces and exits whatever an edit is doing.
"""

from __future__ import annotations

import queue
import threading
import traceback
from typing import Any, Callable

__all__ = ["EditQueue"]


class EditQueue:
    """``submit(fn)`` runs ``fn()`` on one daemon thread, in submission order; ``shutdown()`` stops
    taking new work (queued work is dropped, as a closing tab's is)."""

    def __init__(self, name: str = "edit") -> None:
        self._q: queue.SimpleQueue[Callable[[], Any] | None] = queue.SimpleQueue()
        self._closed = False
        self._lock = threading.Lock()
        self._thread = threading.Thread(target=self._loop, name=name, daemon=True)
        self._thread.start()

    def submit(self, fn: Callable[[], Any]) -> None:
        """Queue ``fn``; RuntimeError once shut down (as an executor's ``submit``)."""
        with self._lock:
            if self._closed:
                raise RuntimeError("the edit queue is shut down")
            self._q.put(fn)

    def shutdown(self, wait: bool = False) -> None:
        """Take no more work; the running edit, if any, finishes on its own. ``wait``: block until
        the thread has ended (only when nothing can hang; the studio never waits)."""
        with self._lock:
            if not self._closed:
                self._closed = True
                self._q.put(None)
        if wait:
            self._thread.join()

    def _loop(self) -> None:
        while True:
            fn = self._q.get()
            if fn is None or self._closed:
                return
            try:
                fn()
            except Exception:  # the caller's job reports its own errors; never let the thread die
                traceback.print_exc()

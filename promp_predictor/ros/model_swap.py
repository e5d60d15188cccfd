"""Build a method for a new model off the node's executor thread (no rclpy here).

Building the default method's gain table takes 30 ms for the demo model and 1.6 s for 64
classes. Done in the parameter callback it stalls the executor: poses queue up and arrive as a
burst that the worker's latest-wins slot cannot all classify (predictions missed around every
reload), and a 64-class build overflows the pose queue. So the parameter callback only reads and
validates the file (milliseconds, and a bad file is still refused with the reason), and this
thread builds the method while the old model keeps predicting; ``on_ready`` then hands the result
to the executor thread, which swaps it in for the next pose.

One request at a time: a newer request replaces one not yet started (the newest wins), and
nothing of a replaced model is kept.
"""

from __future__ import annotations

import threading
from collections.abc import Callable


def waker(guard) -> Callable[[], None]:
    """``guard.trigger`` (an rclpy guard condition: its callback runs on the executor thread),
    for another thread to call; a no-op once the guard is destroyed at shutdown."""
    from rclpy.exceptions import InvalidHandle

    def wake() -> None:
        try:
            guard.trigger()
        except InvalidHandle:  # the node is going down: nothing to swap in
            pass

    return wake


class BackgroundBuilder[Job, Built]:
    """A daemon thread that runs ``build(job)`` for the newest requested job and passes
    ``(job, result, error)`` to ``on_done`` (from that thread)."""

    def __init__(self, build: Callable[[Job], Built],
                 on_done: Callable[[Job, Built | None, Exception | None], None],
                 name: str = "model_builder") -> None:
        self._build = build
        self._on_done = on_done
        self._cond = threading.Condition()
        self._job: Job | None = None
        self._closed = False
        self._busy = False
        self._thread = threading.Thread(target=self._run, name=name, daemon=True)
        self._thread.start()

    def request(self, job: Job) -> None:
        """Build ``job`` next (replacing a request not yet started)."""
        with self._cond:
            self._job = job
            self._cond.notify()

    @property
    def idle(self) -> bool:
        """No request waiting and none being built."""
        with self._cond:
            return self._job is None and not self._busy

    def _run(self) -> None:
        while True:
            with self._cond:
                self._cond.wait_for(lambda: self._job is not None or self._closed)
                if self._closed:
                    return
                job, self._job, self._busy = self._job, None, True
            result = error = None
            try:
                try:
                    result, error = self._build(job), None
                except Exception as exc:  # reported through on_done
                    result, error = None, exc
                self._on_done(job, result, error)
            finally:
                del job, result, error  # keep no reference to a model past its swap
                with self._cond:
                    self._busy = False

    def close(self, timeout: float = 10.0) -> None:
        """Stop the thread (a build under way finishes first, up to ``timeout``)."""
        with self._cond:
            self._closed = True
            self._job = None
            self._cond.notify_all()
        self._thread.join(timeout)


MMAP_THRESHOLD_BYTES = 128 * 1024


def pin_mmap_threshold(nbytes: int = MMAP_THRESHOLD_BYTES) -> bool:
    """Keep glibc's malloc from holding on to freed models (True if set).

    glibc serves a block above its mmap threshold (128 KiB at start) with mmap and returns it to
    the system when freed, but it raises the threshold to the size of each such block freed
    (up to 32 MiB). After the first model swap the arrays of the next gain table then come from
    the heap, and freed ones stay there: the node grew by 12% (demo model) and 16% (64 classes)
    over 100 reloads. Setting the threshold (``mallopt(M_MMAP_THRESHOLD)``) turns that
    adjustment off: 100 reloads then cost under 1%. A no-op where there is no glibc.
    """
    import ctypes
    import ctypes.util

    name = ctypes.util.find_library("c")
    try:
        libc = ctypes.CDLL(name or "libc.so.6")
        mallopt = libc.mallopt
    except (OSError, AttributeError):
        return False
    m_mmap_threshold = -3  # malloc.h
    return bool(mallopt(m_mmap_threshold, int(nbytes)))


class ModelSwap:
    """A model change built on a ``BackgroundBuilder`` and handed back: ``request`` a change,
    ``notify`` is called (from the builder thread) once it is built or failed, and ``take`` (on
    the thread that swaps models in) returns the change with the built ``ActiveModel`` or the
    exception that stopped it, or None. The newest result wins."""

    def __init__(self, notify: Callable[[], None]) -> None:
        self._notify = notify
        self._lock = threading.Lock()
        self._result: object = None
        self._builder = BackgroundBuilder(self._build, self._done, name="model_swap")

    @staticmethod
    def _build(change):
        from promp_predictor.core.model_loading import build_active

        return build_active(change.path, change.model, change.method_name, change.model_path)

    def _done(self, change, active, error: Exception | None) -> None:
        with self._lock:
            self._result = (change, active if error is None else error)
        self._notify()

    def request(self, change) -> None:
        """Build ``change`` (a ``model_loading.ModelChange``; None: nothing) next."""
        if change is not None:
            self._builder.request(change)

    def take(self):
        """The newest result since the last call, ``(change, ActiveModel or Exception)``, or
        None."""
        with self._lock:
            result, self._result = self._result, None
        return result

    def close(self) -> None:
        self._builder.close()

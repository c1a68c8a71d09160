"""Two threads around a loop: work done ahead of it, and work done behind it.

``msdpn-bench predict`` reads and renders frame i+1 (:func:`ahead`) and writes frame i-1
(:class:`Behind`) while the model runs frame i, each through a small bounded queue, so memory
holds a few frames however long the input is. numpy, OpenCV, torch and the bag readers release
the GIL in their heavy parts, so the three stages overlap on a multi-core CPU.

An exception in either thread is raised again in the calling thread, with its traceback; a
caller that stops early (an exception, ``KeyboardInterrupt``, a ``break``) stops the thread
after its current item and closes the iterable it was reading.
"""

from __future__ import annotations

import queue
import threading
from collections.abc import Callable, Iterable, Iterator
from typing import Any, Generic, TypeVar

T = TypeVar("T")
U = TypeVar("U")

#: Seconds a blocked queue operation waits before looking at the stop flag again (and, in the
#: calling thread, before letting a pending signal handler run).
POLL_S = 0.1

_DONE = object()


class _Failed:
    def __init__(self, exc: BaseException) -> None:
        self.exc = exc


def _put(q: queue.Queue, item: Any, stop: threading.Event) -> bool:
    """Put ``item`` unless ``stop`` is set first; True when it was put."""
    while not stop.is_set():
        try:
            q.put(item, timeout=POLL_S)
            return True
        except queue.Full:
            continue
    return False


def _get(q: queue.Queue) -> Any:
    while True:
        try:
            return q.get(timeout=POLL_S)
        except queue.Empty:
            continue


def ahead(items: Iterable[T], work: Callable[[T], U], size: int = 2, name: str = "msdpn-ahead") -> Iterator[U]:
    """``work(item)`` for each of ``items``, in order, computed in a thread up to ``size``
    results ahead of the consumer. The thread also iterates ``items`` (a generator's own work,
    such as reading a file, happens there too) and closes it when it stops."""
    q: queue.Queue = queue.Queue(maxsize=max(1, size))
    stop = threading.Event()

    def run() -> None:
        it = iter(items)
        try:
            for item in it:
                if not _put(q, work(item), stop):
                    return
            _put(q, _DONE, stop)
        except BaseException as exc:  # handed to the consumer, raised there
            _put(q, _Failed(exc), stop)
        finally:
            close = getattr(it, "close", None)
            if close is not None:
                close()

    thread = threading.Thread(target=run, name=name, daemon=True)
    thread.start()
    try:
        while True:
            got = _get(q)
            if got is _DONE:
                return
            if isinstance(got, _Failed):
                raise got.exc
            yield got
    finally:
        stop.set()
        thread.join()


class Behind(Generic[T]):
    """Calls ``work(item)`` in a thread for each item :meth:`put` hands it, in order, at most
    ``size`` items behind. ``with Behind(work) as behind: behind.put(x)``: leaving the block
    waits for the last item (or, on an exception, stops after the current one) and raises an
    error ``work`` raised."""

    def __init__(self, work: Callable[[T], Any], size: int = 2, name: str = "msdpn-behind") -> None:
        self._work = work
        self._q: queue.Queue = queue.Queue(maxsize=max(1, size))
        self._stop = threading.Event()
        self._error: BaseException | None = None
        self._thread = threading.Thread(target=self._run, name=name, daemon=True)

    def _run(self) -> None:
        while True:
            try:
                item = self._q.get(timeout=POLL_S)
            except queue.Empty:
                if self._stop.is_set():
                    return
                continue
            if item is _DONE or self._stop.is_set():
                return
            try:
                self._work(item)
            except BaseException as exc:  # raised in the caller's thread at its next put or exit
                self._error = exc
                self._stop.set()
                return

    def _raise(self) -> None:
        if self._error is not None:
            error, self._error = self._error, None
            raise error

    def put(self, item: T) -> None:
        """Queue ``item`` (waits while ``size`` are queued); raises what ``work`` raised before."""
        self._raise()
        if not _put(self._q, item, self._stop):
            self._raise()

    def __enter__(self) -> Behind[T]:
        self._thread.start()
        return self

    def __exit__(self, exc_type: type[BaseException] | None, *_: object) -> None:
        if exc_type is None:
            _put(self._q, _DONE, self._stop)  # after the queued items; not if work failed
        else:
            self._stop.set()
        self._thread.join()
        if exc_type is None:
            self._raise()

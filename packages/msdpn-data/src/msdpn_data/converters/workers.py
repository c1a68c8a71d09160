"""Converting sequences in worker processes: what ``convert --workers N`` runs.

Each worker, a process of a ``ProcessPoolExecutor`` forked from a fresh fork server (spawned
where there is none), takes one sequence at a time,
builds its job again from the sources (``SequenceJob.reopen``), converts it into the
``SequenceStager`` the writer made for it (checking, encoding and writing the batch files
there) and sends every event (:mod:`~msdpn_data.converters.events`) on one queue, then
:class:`SequenceDone`, or a :class:`WorkerEnded` if it stopped before. The main process, which holds the
store's lock, commits the batches as they come: a sequence's in the order they were staged, so
the store does not depend on which worker ends first.

A worker dies with the main process (a thread waits on the parent's sentinel), so a ``kill -9``
of the conversion leaves nothing running; it ignores SIGINT, so that Ctrl-C stops it through
the main process, after it has staged what it converted.
"""

from __future__ import annotations

import os
import pickle
import signal
import threading
import traceback
from collections.abc import Callable, Iterator, Sequence
from concurrent.futures import ProcessPoolExecutor
from contextlib import ExitStack, contextmanager
from dataclasses import dataclass
from multiprocessing import forkserver, get_all_start_methods, get_context, parent_process
from multiprocessing.context import BaseContext
from queue import Empty
from typing import TYPE_CHECKING, Any

from msdpn_core.errors import MsdpnError

from msdpn_data.converters.events import BatchStaged, ConversionEvent, SequenceDone
from msdpn_data.converters.jobs import SequenceJob
from msdpn_data.converters.sequence import convert_sequence

if TYPE_CHECKING:
    from msdpn_data.store.batching import SequenceStager

_channel: tuple[Any, Any] | None = None  # this worker's (event queue, stop event)
#: Thread pools a worker's libraries start (BLAS for numpy's matrix products, OpenCV): one thread
#: each, unless the user set them. N workers whose BLAS each spin a thread per core oversubscribe
#: the machine: two workers on 2 cores spent 5.2 s of CPU on what one thread each does in 1.9 s.
THREAD_LIMITS = ("OMP_NUM_THREADS", "OPENBLAS_NUM_THREADS", "MKL_NUM_THREADS", "OPENCV_FOR_THREADS_NUM")


class WorkerTraceback(Exception):
    """The traceback of an error in a worker: the cause of the error the main process raises."""


class _Stopped(Exception):
    """Raised in a worker when the main process has asked it to stop."""


@dataclass(frozen=True)
class WorkerEnded:
    """A worker gave ``sequence`` up before its end: asked to by the main process (``error`` is
    ``None``), or because converting it raised ``error`` (``traceback``: the worker's, as text)."""

    sequence: str
    error: BaseException | None = None
    traceback: str = ""


def convert_in_workers(jobs: Sequence[SequenceJob], stagers: Sequence[SequenceStager], workers: int,
                       handle: Callable[[ConversionEvent], None]) -> None:
    """Convert ``jobs[i]`` into ``stagers[i]`` in ``workers`` processes, passing each event of
    :func:`~msdpn_data.converters.sequence.convert_sequence` to ``handle(event)`` here, and
    :class:`SequenceDone` when a sequence is converted.

    A worker's error stops the others (each after staging what it converted, which is still
    handled) and is raised then, with the worker's traceback as its cause.
    """
    missing = next((job.name for job in jobs if job.reopen is None), None)
    if missing is not None:
        raise ValueError(f"sequence {missing}: the job has no reopen, so a worker cannot build it")
    ctx = _context(jobs)
    events, stop = ctx.Queue(), ctx.Event()
    failure: tuple[BaseException, str] | None = None  # the first error, and its traceback
    with ProcessPoolExecutor(max_workers=min(workers, len(jobs)), mp_context=ctx,
                             initializer=_start_worker, initargs=(events, stop)) as pool:
        with _one_thread_each():  # the workers start in submit and read the environment
            futures = [pool.submit(_run, job.reopen, stager) for job, stager in zip(jobs, stagers, strict=True)]
        running = len(jobs)
        try:
            while running:
                try:
                    event = events.get(timeout=0.5)
                except Empty:
                    dead = next((f.exception() for f in futures
                                 if f.done() and not f.cancelled() and f.exception()), None)
                    if dead is not None:  # a worker process died (BrokenProcessPool)
                        raise dead from None
                    continue
                if isinstance(event, WorkerEnded):
                    running -= 1
                    if event.error is not None and failure is None:
                        failure = event.error, event.traceback
                        running -= _stop(stop, futures)
                    continue
                running -= isinstance(event, SequenceDone)
                handle(event)
        except BaseException:
            _stop(stop, futures)  # leaving the pool waits for the running ones to stop
            raise
    if failure is not None:
        raise failure[0] from WorkerTraceback(failure[1])


def _context(jobs: Sequence[SequenceJob]) -> BaseContext:
    """How the workers start: forked from a fork server (started fresh, like a spawned process,
    so it holds none of this process's open files or threads) that imported this module and the
    jobs' converters once, where there is one; else spawned. Spawning each worker made each
    import them again: about 0.4 s of a core each, on a conversion of 160 KITTI frames that two
    workers finish in 5 s."""
    if "forkserver" not in get_all_start_methods():
        return get_context("spawn")
    converters = {getattr(getattr(job.reopen, "func", job.reopen), "__module__", None) for job in jobs}
    return _fork_server(sorted(m for m in converters if m))


def start_early(converter: str) -> None:
    """Start the workers' fork server now, importing ``converter`` (a module name), while this
    process reads the sources: ``convert --workers N`` calls it as it parses the option, so that
    the server's start (about 0.3 s) overlaps the main process's own, not the conversion."""
    if "forkserver" in get_all_start_methods():
        with _one_thread_each():  # the server reads the environment the workers will have
            _fork_server([converter])
            forkserver.ensure_running()


def _fork_server(converters: Sequence[str]) -> BaseContext:
    """The fork-server context, its server to import ``converters`` if it is not running yet."""
    ctx = get_context("forkserver")
    # the main module first: a worker then need not import it (the msdpn-data script imports the CLI)
    ctx.set_forkserver_preload(["__main__", __name__, *converters])
    return ctx


@contextmanager
def _one_thread_each() -> Iterator[None]:
    """:data:`THREAD_LIMITS` at 1 in this process's environment, for the processes it starts."""
    added = [name for name in THREAD_LIMITS if name not in os.environ]
    os.environ.update(dict.fromkeys(added, "1"))
    try:
        yield
    finally:
        for name in added:
            del os.environ[name]


def _stop(stop: Any, futures: list[Any]) -> int:
    """Ask the running workers to stop at their next frame and cancel the sequences no worker has
    begun; returns how many were cancelled."""
    stop.set()
    return sum(f.cancel() for f in futures)


def _start_worker(events: Any, stop: Any) -> None:
    global _channel
    _channel = events, stop
    events.cancel_join_thread()  # exiting never waits on unread events (none are, normally)
    signal.signal(signal.SIGINT, signal.SIG_IGN)
    parent = parent_process()
    if parent is not None:
        threading.Thread(target=_exit_with, args=(parent,), daemon=True).start()


def _exit_with(parent: Any) -> None:
    parent.join()  # returns when the main process has gone, however it went
    os._exit(1)


def _run(reopen: Callable[[ExitStack], SequenceJob], stager: SequenceStager) -> None:
    """A worker's task: convert one sequence; its last event is :class:`SequenceDone`, or
    :class:`WorkerEnded` (asked to stop, or an error)."""
    assert _channel is not None
    events, stop = _channel
    name = stager.sequence

    def emit(event: ConversionEvent) -> None:
        if stop.is_set() and not isinstance(event, BatchStaged):  # what is staged is committed
            raise _Stopped
        events.put(event)

    try:
        with ExitStack() as stack:
            convert_sequence(reopen(stack), stager, emit)
    except _Stopped:
        events.put(WorkerEnded(name))
        return
    except BaseException as exc:
        events.put(WorkerEnded(name, _portable(exc), traceback.format_exc()))
        return
    events.put(SequenceDone(name))


def _portable(exc: BaseException) -> BaseException:
    """``exc`` if it survives pickling, else an error with its message (errors whose constructor
    takes other arguments than their message do not)."""
    try:
        pickle.loads(pickle.dumps(exc))
    except Exception:
        return MsdpnError(str(exc)) if isinstance(exc, MsdpnError) else RuntimeError(f"{type(exc).__name__}: {exc}")
    return exc

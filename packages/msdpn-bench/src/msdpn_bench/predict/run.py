"""``msdpn-bench predict`` on many frames: a source, the streaming predictor, a writer, a summary.

Three stages overlap: a thread reads and renders the next frames
(:meth:`~msdpn_bench.predict.Predictor.predict_stream`), the calling thread runs the model, and
another thread writes the finished frames (:class:`~msdpn_bench.predict.pipeline.Behind`); each hands on
through a queue of two frames, so memory stays flat however long the recording is.

SIGINT or SIGTERM stops the run after the frame in hand: what was written is finished (an MCAP
or bag gets its index and footer) and the summary says ``"interrupted": "SIGINT"`` (or
``"SIGTERM"``); a second signal stops at once, and still finishes the file. Any other error
removes what was written.
"""

from __future__ import annotations

import contextlib
import json
import signal
import sys
import threading
import time
from collections import Counter
from collections.abc import Callable, Iterator
from typing import Any

import cv2
import numpy as np

from msdpn_bench.predict.frames import DepthFrame
from msdpn_bench.predict.pipeline import Behind
from msdpn_bench.predict.predictor import Predictor
from msdpn_bench.predict.sources import BagFrames, StoreFrames
from msdpn_bench.predict.writers import StreamWriter

#: Frames between two progress lines when there is no bar (a log file).
LOG_EVERY = 100
#: The stages each frame's wall time is reported for, in the summary's ``timings_ms``.
STAGES = ("read", "render", "model", "write")


class Stop(threading.Event):
    """Set by the first SIGINT or SIGTERM; ``signal`` is its number (0: none)."""

    signal: int = 0


@contextlib.contextmanager
def one_opencv_thread() -> Iterator[None]:
    """OpenCV on one thread while the model runs: the reader, renderer and writer threads each
    take a core's share beside the model's threads; OpenCV's own pool would take every core,
    and a model thread it preempts holds up all the others at the next barrier."""
    threads = cv2.getNumThreads()
    cv2.setNumThreads(1)
    try:
        yield
    finally:
        cv2.setNumThreads(threads)


@contextlib.contextmanager
def stop_on_signals() -> Iterator[Stop]:
    """An event SIGINT and SIGTERM set (a second one raises ``KeyboardInterrupt``); the
    previous handlers come back on leaving. Off the main thread, where Python cannot handle
    signals, the event is never set."""
    stop = Stop()
    if threading.current_thread() is not threading.main_thread():
        yield stop
        return

    def handler(signum: int, _frame: Any) -> None:
        if stop.is_set():
            raise KeyboardInterrupt
        stop.signal = signum
        stop.set()

    previous = {sig: signal.signal(sig, handler) for sig in (signal.SIGINT, signal.SIGTERM)}
    try:
        yield stop
    finally:
        for sig, old in previous.items():
            signal.signal(sig, old)


def percentiles_ms(seconds: list[float]) -> dict[str, float | None]:
    """``{"p50": ms, "p95": ms}`` of a list of durations in seconds (``None`` for none)."""
    if not seconds:
        return {"p50": None, "p95": None}
    p50, p95 = np.percentile(np.asarray(seconds) * 1e3, [50, 95])
    return {"p50": round(float(p50), 3), "p95": round(float(p95), 3)}


class _Progress:
    """A bar on a terminal, else a line every :data:`LOG_EVERY` frames."""

    def __init__(self, total: int, bar: bool, echo: Callable[[str], None]) -> None:
        self.total, self.echo, self.done, self.start = total, echo, 0, time.perf_counter()
        self.bar = None
        if bar:
            from tqdm import tqdm

            self.bar = tqdm(total=total, unit="frame", desc="predict", file=sys.stderr, dynamic_ncols=True)

    def update(self) -> None:
        self.done += 1
        if self.bar is not None:
            self.bar.update(1)
        elif self.done % LOG_EVERY == 0:
            rate = self.done / max(time.perf_counter() - self.start, 1e-9)
            self.echo(f"predict: {self.done}/{self.total} frames, {rate:.2f} frames/s")

    def close(self) -> None:
        if self.bar is not None:
            self.bar.close()


def run(predictor: Predictor, source: BagFrames | StoreFrames, writer: StreamWriter, *, progress: bool = False,
        echo: Callable[[str], None] = print, setup_s: float = 0.0) -> dict[str, Any]:
    """Predict every frame of ``source`` into ``writer``; writes and returns the summary.

    Args:
        predictor: the model.
        source: the frames (with ``total``, ``skipped`` and ``describe()``).
        writer: the output.
        progress: a progress bar (else a line every :data:`LOG_EVERY` frames).
        echo: where progress lines go.
        setup_s: seconds spent before (loading the model, indexing the recording), reported.
    """
    times: dict[str, list[float]] = {k: [] for k in STAGES}
    written: list[int] = []
    written_at: list[float] = []
    interrupted: str | None = None
    bar = _Progress(source.total - len(source.skipped), progress, echo)

    def write(out: DepthFrame) -> None:
        t0 = time.perf_counter()
        writer.write(out)
        times["write"].append(time.perf_counter() - t0)
        written.append(out.frame.index)
        written_at.append(time.perf_counter())
        for k in ("read", "render", "model"):
            times[k].append(out.timings[k])
        bar.update()

    start = time.perf_counter()
    try:
        with stop_on_signals() as stop, one_opencv_thread():
            try:
                with Behind(write, size=2, name="msdpn-write") as behind, \
                        contextlib.closing(predictor.predict_stream(source)) as stream:
                    for out in stream:
                        behind.put(out)
                        if stop.is_set():
                            break
            except KeyboardInterrupt:  # a second signal, or Ctrl-C where no handler was set
                stop.signal = stop.signal or signal.SIGINT
                stop.set()
            interrupted = signal.Signals(stop.signal).name if stop.is_set() else None
            wall = time.perf_counter() - start
            writer.finish()
    except BaseException:
        writer.discard()
        raise
    finally:
        bar.close()
    rates = _rates(len(written), wall, [t - start for t in written_at])
    summary = _summary(predictor, source, writer, written, times, rates, setup_s, interrupted)
    writer.summary_path.write_text(json.dumps(summary, indent=2) + "\n")
    return summary


def _rates(count: int, wall: float, done_at: list[float]) -> dict[str, float | None]:
    """How fast the stream went: ``frames_per_s`` over its whole wall time; ``first_frame_s``, the
    seconds to the first frame written (reading, rendering and the model's first forward, which
    sets up its kernels and memory); ``steady_frames_per_s``, the rate after it (the pipeline's
    throughput, what a long recording approaches; ``None`` below two frames)."""
    steady = (count - 1) / (done_at[-1] - done_at[0]) if count > 1 and done_at[-1] > done_at[0] else None
    return {"frames_per_s": round(count / wall, 3) if wall > 0 else None,
            "steady_frames_per_s": round(steady, 3) if steady is not None else None,
            "first_frame_s": round(done_at[0], 3) if done_at else None, "stream_s": round(wall, 3)}


def _summary(predictor: Predictor, source: BagFrames | StoreFrames, writer: StreamWriter, written: list[int],
             times: dict[str, list[float]], rates: dict[str, float | None], setup_s: float,
             interrupted: str | None) -> dict[str, Any]:
    cfg = predictor.config
    skipped = source.skipped
    h, w = cfg.size
    return {
        "out": str(writer.path), "format": writer.kind, "source": source.describe(),
        "model": {"name": cfg.model, "model_args": cfg.builder_args, "input_method": predictor.input_method,
                  "weights": predictor.source, "backend": predictor.backend, "device": predictor.runs_on,
                  "precision": predictor.precision, "precision_choice": predictor.choice,
                  "depth_range": list(predictor.depth_range) if predictor.depth_range else None},
        "input_size": [h, w], "crop": list(cfg.data.crop) if isinstance(cfg.data.crop, tuple) else cfg.data.crop,
        "output_size": writer.output_size,
        "frames_total": source.total, "frames_written": len(written), "frames_skipped": len(skipped),
        "skip_reasons": dict(Counter(s.reason for s in skipped)),
        "skipped": [{"frame": s.index, "stamp": s.stamp, "reason": s.reason} for s in skipped],
        "interrupted": interrupted,
        "frames_not_reached": source.total - len(skipped) - len(written),
        "first_frame": written[0] if written else None, "last_frame": written[-1] if written else None,
        "messages": dict(getattr(writer, "counts", {})),
        "timings_ms": {k: percentiles_ms(v) for k, v in times.items()},
        "frame_ms": frame_split(times["model"][_trial_frames(predictor):], rates["steady_frames_per_s"]),
        **rates, "setup_s": round(setup_s, 3),
    }


def _trial_frames(predictor: Predictor) -> int:
    """The first frames ``--precision auto`` ran every variant on (0 without a trial)."""
    return predictor.choice["frames"] + 1 if predictor.choice else 0


def frame_split(model_s: list[float], steady_frames_per_s: float | None) -> dict[str, float | None]:
    """How a frame's time divides: ``period`` (ms between two frames written, at the steady
    rate), ``model`` (the median forward, ms) and ``rest``: the period beyond the model, what
    reading, rendering and writing add to it although they run in threads of their own (they
    take the same cores); ``model_share`` is model over period."""
    if not model_s or not steady_frames_per_s:
        return {"period": None, "model": None, "rest": None, "model_share": None}
    period, model = 1e3 / steady_frames_per_s, float(np.median(model_s)) * 1e3
    return {"period": round(period, 3), "model": round(model, 3), "rest": round(period - model, 3),
            "model_share": round(model / period, 4)}


def summary_line(summary: dict[str, Any]) -> str:
    """One line for the terminal: what was written, skipped and how fast."""
    t = summary["timings_ms"]
    parts = [f"wrote {summary['frames_written']} frames to {summary['out']}"]
    if summary["frames_skipped"]:
        reasons = ", ".join(f"{n} {r}" for r, n in summary["skip_reasons"].items())
        parts.append(f"skipped {summary['frames_skipped']} ({reasons})")
    if summary["interrupted"]:
        parts.append(f"interrupted by {summary['interrupted']}")
    rate = summary["frames_per_s"]
    split = summary["frame_ms"]
    share = f", {split['model_share']:.0%} of a frame's time" if split["model_share"] is not None else ""
    parts.append(f"{rate if rate is not None else 0:.2f} frames/s ({summary['model']['precision']}; model p50 "
                 f"{t['model']['p50']} ms{share})")
    return "; ".join(parts)



def exit_code(summary: dict[str, Any]) -> int:
    """0, or for a run a signal stopped the shell's ``128 + signal number`` (130 for SIGINT,
    143 for SIGTERM): the output is finished, but not the whole recording."""
    name = summary["interrupted"]
    return 128 + int(signal.Signals[name]) if name else 0

"""What the node does with a bad message, and what it reports of its health.

A bad message is a data error: it cannot be helped by stopping, and the next one may be good.
Its frame is skipped (:class:`Skipped`), counted by reason (:data:`REASONS`) and logged at most
once every :data:`LOG_EVERY` seconds per reason, naming the topic, the reason and the count so
far. An exception that is not ours, raised while one frame is processed, is that frame's
failure too, its type in the log. :class:`Health` keeps those counts, the failures in a row
(``--max-failures``), the last latency and the rate, and gives the values of the node's
``/diagnostics`` status. Nothing here imports ROS.
"""

from __future__ import annotations

import threading
import time
from dataclasses import dataclass, field

from msdpn_core.errors import MsdpnError

from msdpn_ros.pairing import PairCounts

#: Why a frame is skipped, in the order counts are shown: what the decoders and the rig's checks
#: say (an Image's encoding or short data, an image of another size than the rig's camera, a
#: scan of another beam layout than its laser, a CompressedImage that does not decode, a stamp
#: older than the last on its topic), another message we cannot use, and an exception not ours.
REASONS = ("unsupported encoding", "short image data", "image size", "scan layout", "undecodable image",
           "stamp backwards", "bad message", "unexpected error")
#: Seconds between two log lines of the same reason.
LOG_EVERY = 5.0
#: ``DiagnosticStatus`` levels (diagnostic_msgs): all is well, frames fail.
OK, WARN = 0, 1


class Skipped(Exception):  # noqa: N818 (not an error of the node: one frame is skipped)
    """A frame skipped: ``reason`` (one of :data:`REASONS`), the topic of the bad message and
    what was wrong with it."""

    def __init__(self, reason: str, topic: str, detail: str) -> None:
        super().__init__(f"{topic}: {reason}: {detail}")
        self.reason, self.topic, self.detail = reason, topic, detail


def skipped(exc: BaseException, topic: str) -> Skipped:
    """``exc``, raised while a message of ``topic`` was used, as the frame's :class:`Skipped`:
    the reason of a decoder's :class:`~msdpn_data.ros.messages.MessageError`, ``bad message``
    for another of ours, ``unexpected error`` (with the exception's type) for any other."""
    if isinstance(exc, Skipped):
        return exc
    if isinstance(exc, MsdpnError):
        return Skipped(getattr(exc, "reason", "bad message"), topic, str(exc))
    return Skipped("unexpected error", topic, f"{type(exc).__name__}: {exc}")


@dataclass
class Health:
    """The skip counts, the failures in a row and the figures of ``/diagnostics``.

    Attributes:
        counts: the pairing's and the queue's counts (:class:`~msdpn_ros.pairing.PairCounts`).
        skipped: frames skipped, by reason (every reason of :data:`REASONS`).
        in_a_row: frames skipped since the last one published.
        latency: seconds from the last published image's stamp to its depth (``None``: none yet).
    """

    counts: PairCounts
    skipped: dict[str, int] = field(default_factory=lambda: dict.fromkeys(REASONS, 0))
    in_a_row: int = 0
    latency: float | None = None
    _logged: dict[str, float] = field(default_factory=dict)  # reason -> when it was last logged
    _last: tuple[float, int, int] | None = None  # the last status: when, published, skipped
    _lock: threading.Lock = field(default_factory=threading.Lock)

    def skip(self, failure: Skipped, now: float | None = None) -> str | None:
        """Count a skipped frame; returns the warning to log, or ``None`` while its reason was
        logged less than :data:`LOG_EVERY` seconds ago.

        Args:
            failure: the frame's failure.
            now: seconds (``time.monotonic()`` by default).
        """
        now = time.monotonic() if now is None else now
        with self._lock:
            self.skipped[failure.reason] = self.skipped.get(failure.reason, 0) + 1
            self.in_a_row += 1
            if now - self._logged.get(failure.reason, -float("inf")) < LOG_EVERY:
                return None
            self._logged[failure.reason] = now
            n = self.skipped[failure.reason]
        detail = failure.detail.removeprefix(f"{failure.topic}: ")  # the decoders name the topic too
        return f"skipped {n} frame{'s' * (n != 1)} so far for {failure.reason} on {failure.topic}: {detail}"

    def published(self, latency: float) -> None:
        """A frame was published, ``latency`` seconds after its image's stamp."""
        with self._lock:
            self.in_a_row, self.latency = 0, latency

    def summary(self) -> str:
        """The skipped frames, for the line of counts at exit: ``skipped 2 (image size 1, ...)``."""
        seen = ", ".join(f"{r} {n}" for r, n in self.skipped.items() if n)
        return f"skipped {sum(self.skipped.values())}" + (f" ({seen})" if seen else "")

    def status(self, now: float | None = None) -> tuple[int, str, list[tuple[str, str]]]:
        """The ``/diagnostics`` status now: its level (:data:`WARN` while frames fail: the last
        frame, or one since the last status, was skipped), its message and its values.

        Args:
            now: seconds (``time.monotonic()`` by default); the rate is over the time since the
                last status.
        """
        now = time.monotonic() if now is None else now
        c = self.counts
        with self._lock:
            total = sum(self.skipped.values())
            when, published, before = self._last or (now, c.published, total)
            self._last = (now, c.published, total)
            failing = self.in_a_row > 0 or total > before
            values = [("published", str(c.published))]
            values += [(f"skipped {r}", str(n)) for r, n in self.skipped.items()]
            values += [("stale", str(c.stale)), ("unpaired", str(c.unpaired)), ("uncalibrated", str(c.uncalibrated)),
                       ("last latency ms", "" if self.latency is None else f"{self.latency * 1e3:.1f}"),
                       ("rate Hz", f"{(c.published - published) / (now - when):.2f}" if now > when else "0.00")]
            message = (f"frames failing: {self.in_a_row} in a row, {total} skipped so far" if failing
                       else f"publishing depth; {total} frames skipped so far")
        return (WARN if failing else OK), message, values

"""Pairing images with scans by stamp, and the queue between the subscribers and the model.

A live node cannot wait to see every scan before deciding, as ``msdpn-data convert rosbag``
does over a whole bag: :class:`StampPairer` pairs an image, as soon as it arrives, with the
buffered scan nearest its stamp within ``slop`` seconds; an image with none waits for the next
scans and is given up (counted ``unpaired``) once a scan later than ``stamp + slop`` arrives.
With ``slop`` at most half the scan period no two scans lie within ``slop`` of one image, so
the pair is the nearest scan, as the converter pairs. At most :data:`WAITING_IMAGES` images wait;
an older one is then stale, superseded by newer images.

:class:`LatestPair` is the queue policy: one slot that the newest pair replaces. The model
takes the pair in the slot when it is free; a pair replaced before the model took it, or one no
newer than the last pair taken, is stale: dropped and counted. So the node always works on the
newest pair, and its latency does not grow when the model is slower than the camera.

Nothing here imports ROS: stamps are float seconds and messages are opaque.
"""

from __future__ import annotations

import threading
from collections import deque
from dataclasses import dataclass, field
from typing import Any

#: Scans kept for pairing: at 40 Hz, more than a second.
SCAN_BUFFER = 64
#: Images kept waiting for a scan (the oldest is given up first).
WAITING_IMAGES = 8


@dataclass(frozen=True)
class Pair:
    """An image and the scan paired with it.

    Attributes:
        image: the image message.
        scan: the scan message.
        image_stamp: seconds, the image's header stamp.
        scan_stamp: seconds, the scan's header stamp.
    """

    image: Any
    scan: Any
    image_stamp: float
    scan_stamp: float


@dataclass
class PairCounts:
    """What became of the messages so far.

    Attributes:
        images: images received.
        scans: scans received.
        pairs: images paired with a scan.
        unpaired: images given up: no scan within ``slop`` of their stamp.
        stale: dropped by the queue policy: pairs replaced by a newer pair or out of order, and
            images still waiting for a scan when :data:`WAITING_IMAGES` newer ones wait too.
        processed: pairs the model took.
        uncalibrated: pairs taken before the rig could be made (no CameraInfo or tf yet).
        published: depth images published.
        last_stale: the image stamp of the last stale pair or image (seconds), for the log.
    """

    images: int = 0
    scans: int = 0
    pairs: int = 0
    unpaired: int = 0
    stale: int = 0
    processed: int = 0
    uncalibrated: int = 0
    published: int = 0
    last_stale: float | None = None

    def summary(self) -> str:
        """One line of every count."""
        return (f"images {self.images}, scans {self.scans}, pairs {self.pairs}, published {self.published}, "
                f"stale {self.stale}, unpaired {self.unpaired}, uncalibrated {self.uncalibrated}")


class StampPairer:
    """Approximate-time pairing of images with scans, within ``slop`` seconds (not thread-safe;
    :class:`LatestPair` and the node serialise the calls).

    Args:
        slop: the largest ``|image stamp - scan stamp|`` of a pair, seconds (>= 0).
        counts: where the counts go.
    """

    def __init__(self, slop: float, counts: PairCounts) -> None:
        self.slop = float(slop)
        self.counts = counts
        self._scans: deque[tuple[float, Any]] = deque(maxlen=SCAN_BUFFER)
        self._waiting: deque[tuple[float, Any]] = deque()

    def add_scan(self, stamp: float, scan: Any) -> list[Pair]:
        """Buffer a scan; returns the waiting images it pairs (oldest first).

        Args:
            stamp: seconds, the scan's header stamp.
            scan: the scan message.
        """
        self.counts.scans += 1
        self._scans.append((stamp, scan))
        pairs, still = [], deque()
        for t, image in self._waiting:
            if abs(stamp - t) <= self.slop:
                pairs.append(self._pair(t, image, stamp, scan))
            elif stamp > t + self.slop:  # scans come in stamp order: none within slop will come
                self.counts.unpaired += 1
            else:
                still.append((t, image))
        self._waiting = still
        return pairs

    def add_image(self, stamp: float, image: Any) -> Pair | None:
        """The image paired with the buffered scan nearest its stamp within ``slop``, or
        ``None`` (it waits for the next scans).

        Args:
            stamp: seconds, the image's header stamp.
            image: the image message.
        """
        self.counts.images += 1
        best = min(self._scans, key=lambda s: abs(s[0] - stamp), default=None)
        if best is not None and abs(best[0] - stamp) <= self.slop:
            return self._pair(stamp, image, *best)
        if self._scans and self._scans[-1][0] > stamp + self.slop:  # only later scans will come
            self.counts.unpaired += 1
            return None
        if len(self._waiting) == WAITING_IMAGES:  # superseded by newer images before its scan came
            self.counts.stale += 1
            self.counts.last_stale = self._waiting.popleft()[0]
        self._waiting.append((stamp, image))
        return None

    def _pair(self, image_stamp: float, image: Any, scan_stamp: float, scan: Any) -> Pair:
        self.counts.pairs += 1
        return Pair(image, scan, image_stamp, scan_stamp)


@dataclass
class LatestPair:
    """The one-slot queue between the subscribers (:meth:`put`) and the model (:meth:`take`):
    the latest pair wins, stale pairs are dropped and counted.

    Attributes:
        counts: the counts ``stale`` and ``processed`` go to.
    """

    counts: PairCounts
    _slot: Pair | None = None
    _taken: float = float("-inf")
    _cond: threading.Condition = field(default_factory=threading.Condition)

    def put(self, pair: Pair) -> None:
        """Offer a pair: it replaces the one waiting in the slot (which becomes stale), or is
        stale itself if it is no newer than the newest pair seen.

        Args:
            pair: the new pair.
        """
        with self._cond:
            newest = max(self._taken, self._slot.image_stamp if self._slot else float("-inf"))
            if pair.image_stamp <= newest:
                self._stale(pair)
                return
            if self._slot is not None:
                self._stale(self._slot)
            self._slot = pair
            self._cond.notify()

    def take(self, timeout: float) -> Pair | None:
        """The pair in the slot (emptying it), waiting up to ``timeout`` seconds; ``None`` if
        none came.

        Args:
            timeout: seconds to wait for a pair.
        """
        with self._cond:
            if self._slot is None:
                self._cond.wait(timeout)
            pair, self._slot = self._slot, None
            if pair is not None:
                self._taken = pair.image_stamp
                self.counts.processed += 1
            return pair

    def _stale(self, pair: Pair) -> None:
        self.counts.stale += 1
        self.counts.last_stale = pair.image_stamp

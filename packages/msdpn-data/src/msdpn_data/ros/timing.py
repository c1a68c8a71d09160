"""How a recording's streams line up in time, in the summary's words: each topic's measured
rate, the image-to-scan (and image-to-depth) offsets, the tolerance that pairs them by default,
what a wider one would pair and mean for a moving robot, and the offset between the two clocks
when nothing pairs. ``convert rosbag`` and ``predict --bag`` say the same (docs/datasets/rosbag.md
measures the default on a real recording).

- **The tolerance** is 12.5 ms unless ``--tolerance-ms`` says otherwise: half the period of a
  40 Hz Hokuyo, whose every image then takes its nearest scan, and for a slower laser the bound
  that keeps an image and its scan within 6 mm of travel at :data:`ROBOT_SPEED` and 0.4 degrees
  of a turn at :data:`ROBOT_TURN_DEG`. Wider, more images pair, each with a scan taken further
  from it; and a clock offset that a strict tolerance refuses (nothing pairs) pairs every image
  with the wrong scan. So the default stays strict, and when it leaves images out the summary
  says how many, the tolerance that pairs them (:func:`skipped_line`) and what it means for a
  moving robot (:func:`motion_text`), for the user to choose. The depth images take
  ``--tolerance-ms`` too (an RGB-D camera stamps its aligned depth like its colour frame).
- **Two clocks.** Each message has its header stamp (the driver's sensor time) and the time the
  bag recorded it; their median difference on a topic (:attr:`StreamTimes.lag_s`) is how far
  the driver's clock leads the recorder's there. When no image pairs, :func:`unpaired_line`
  gives both topics' lags and names the ``--clock`` that pairs them, if one does.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

from msdpn_data.converters.matching import match_nearest

#: The motion a tolerance is put in terms of: a robot driven slowly through a building
#: (docs/your-robot.md asks for that), m/s and degrees/s.
ROBOT_SPEED = 0.5
ROBOT_TURN_DEG = 30.0
#: The clocks ``--clock`` names, in words.
CLOCKS = {"header": "header stamps", "bag": "bag's record times"}


@dataclass(frozen=True)
class StreamTimes:
    """The times of one topic's messages, in bag order.

    Attributes:
        topic: its name.
        header: ``(N,)`` int64 ns, each message's header stamp (0: the publisher left it unset).
        record: ``(N,)`` int64 ns, the time the bag recorded it.
    """

    topic: str
    header: np.ndarray
    record: np.ndarray

    def ns(self, clock: str) -> np.ndarray:
        """``(N,)`` int64 ns on ``clock``: the header stamps (the record time where a stamp is
        unset), or the record times (``"bag"``)."""
        return self.record if clock == "bag" else np.where(self.header != 0, self.header, self.record)

    def times(self, clock: str) -> np.ndarray:
        """``(N,)`` float seconds on ``clock`` (:meth:`ns`)."""
        return self.ns(clock) * 1e-9

    def period_s(self, clock: str) -> float | None:
        """The median gap between consecutive messages, seconds (``None``: fewer than two, or
        all at one time)."""
        gaps = np.diff(np.sort(self.ns(clock)))
        gaps = gaps[gaps > 0]
        return float(np.median(gaps)) * 1e-9 if gaps.size else None

    def rate_text(self, clock: str) -> str:
        """``/scan 7.51 Hz``: the rate of :meth:`period_s`."""
        period = self.period_s(clock)
        return f"{self.topic} {1 / period:.3g} Hz" if period else f"{self.topic} (one time only)"

    @property
    def lag_s(self) -> float | None:
        """How far the header stamps lead the record times, seconds: the median over the
        messages with a stamp (``None``: none has one)."""
        stamped = self.header != 0
        return float(np.median(self.header[stamped] - self.record[stamped])) * 1e-9 if stamped.any() else None


def nearest_offsets(query: np.ndarray, reference: np.ndarray) -> np.ndarray:
    """``(N,)`` seconds from each ``query`` time to the nearest ``reference`` time (both
    seconds; ``inf`` without references)."""
    if not reference.size:
        return np.full(query.shape, np.inf)
    return np.abs(reference[match_nearest(query, reference, np.inf)] - query)


def rates_line(name: str, streams: Sequence[StreamTimes], clock: str) -> str:
    """``NAME: measured rates: /image 15 Hz, /scan 7.51 Hz``."""
    return f"{name}: measured rates: {', '.join(s.rate_text(clock) for s in streams)}"


def offsets_line(name: str, what: str, offsets: np.ndarray, tolerance: float, flag: str) -> str:
    """The offsets of every image to its nearest ``what`` (median, p95) and the tolerance, as the
    ``flag`` that sets it."""
    med, p95 = np.percentile(offsets, [50, 95]) * 1e3
    return f"{name}: image-to-{what} offset median {med:.2f} ms, p95 {p95:.2f} ms ({flag} {tolerance * 1e3:g})"


def motion_text(seconds: float, fx: float | None = None) -> str:
    """What ``seconds`` between an image and its scan mean for a moving robot."""
    turn = ROBOT_TURN_DEG * seconds
    pixels = f", {fx * math.tan(math.radians(turn)):.0f} px across this camera" if fx else ""
    return (f"in {seconds * 1e3:.3g} ms a robot moves {ROBOT_SPEED * seconds * 1e3:.0f} mm at "
            f"{ROBOT_SPEED:g} m/s and turns {turn:.2g} deg at {ROBOT_TURN_DEG:g} deg/s{pixels}")


def skipped_line(name: str, what: str, offsets: np.ndarray, tolerance: float, flag: str,
                 period: float | None, fx: float | None = None) -> str | None:
    """When images have no ``what`` within ``tolerance``: how many, the tolerance that would
    pair them (``flag``) and what it means in robot motion; images further than a ``period``
    from every message (gaps in the recording) are counted apart. ``None`` when none is left out."""
    out = offsets > tolerance + 1e-12
    if not out.any():
        return None
    far = out & (offsets > (period or np.inf))
    near = out & ~far
    parts = [f"{name}: {int(out.sum())} of {offsets.size} images have no {what} within {tolerance * 1e3:.3g} ms"]
    if near.any():
        need = math.ceil(float(offsets[near].max()) * 1e4) / 1e4  # up to the next 0.1 ms
        pairs = "pairs them" if not far.any() else f"pairs {int(near.sum())} of them"
        parts.append(f"{flag} {need * 1e3:g} {pairs} ({motion_text(need, fx)})")
    if far.any():
        parts.append(f"{int(far.sum())} are more than a period ({period * 1e3:.3g} ms) from every {what}: "  # type: ignore[operator]
                     f"gaps in the recording, or clocks that disagree (--clock)")
    return ": ".join(parts[:2]) + "".join(f"; {p}" for p in parts[2:])


def _leads(lag: float, first: bool) -> str:
    them = "the bag's record times" if first else "them"
    return f"lead {them} by {lag:.3g} s" if lag >= 0 else f"trail {them} by {-lag:.3g} s"


def unpaired_line(image: StreamTimes, reference: StreamTimes, what: str, clock: str, tolerance: float,
                  flag: str) -> str:
    """Why no image of ``image`` has a ``what`` of ``reference`` within ``tolerance`` on ``clock``,
    in one line: how far the nearest is, how far the header stamps lead the bag's record times
    on each topic, and the ``--clock`` that pairs them, if one does (else ``flag`` to widen)."""
    near = nearest_offsets(image.times(clock), reference.times(clock))
    line = (f"none of the {near.size} images of {image.topic} has a {what} of {reference.topic} within "
            f"{tolerance * 1e3:.3g} ms on the {CLOCKS[clock]} (the nearest are {float(np.median(near)):.3g} s "
            f"away, median)")
    lags = [(s.topic, s.lag_s) for s in (reference, image)]
    if all(lag is not None for _, lag in lags):
        said = " and ".join(f"{_leads(lag, k == 0)} on {topic}" for k, (topic, lag) in enumerate(lags))  # type: ignore[arg-type]
        line += f": header stamps {said}"
    other = "bag" if clock == "header" else "header"
    paired = nearest_offsets(image.times(other), reference.times(other)) <= tolerance + 1e-12
    if paired.any():
        return f"{line}; use --clock {other} ({int(paired.sum())} of {paired.size} images pair on its times)"
    return f"{line}; check the topics, or widen {flag}"

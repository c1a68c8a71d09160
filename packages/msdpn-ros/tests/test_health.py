"""What the node does with a bad frame: counted by reason, logged at most every few seconds per
reason, and the values of its /diagnostics status (no ROS needed)."""

from __future__ import annotations

import numpy as np
from msdpn_data.ros.messages import UnsupportedEncoding
from msdpn_ros.health import LOG_EVERY, OK, REASONS, WARN, Health, Skipped, skipped
from msdpn_ros.pairing import PairCounts


def test_a_skip_is_counted_and_logged_once_every_few_seconds_per_reason() -> None:
    health = Health(PairCounts())
    bad = skipped(UnsupportedEncoding("/cam", "colour encoding '16UC1' is not supported"), "/cam")
    assert bad.reason == "unsupported encoding"
    assert health.skip(bad, now=0.0) == ("skipped 1 frame so far for unsupported encoding on /cam: "
                                         "colour encoding '16UC1' is not supported")
    assert health.skip(bad, now=1.0) is None  # within the few seconds: counted only
    other = skipped(np.linalg.LinAlgError("Singular matrix"), "/cam")  # not ours: its type in the log
    assert other.reason == "unexpected error"
    assert health.skip(other, now=1.5) == "skipped 1 frame so far for unexpected error on /cam: LinAlgError: Singular matrix"
    assert health.skip(bad, now=LOG_EVERY + 0.1).startswith("skipped 3 frames so far for unsupported encoding")
    assert health.in_a_row == 4
    assert health.summary() == "skipped 4 (unsupported encoding 3, unexpected error 1)"


def test_the_status_warns_while_frames_fail() -> None:
    counts = PairCounts()
    health = Health(counts)
    level, _, values = health.status(now=0.0)
    assert level == OK and [k for k, _ in values] == (
        ["published"] + [f"skipped {r}" for r in REASONS] + ["stale", "unpaired", "uncalibrated", "last latency ms",
                                                             "rate Hz"])
    health.skip(Skipped("image size", "/cam", "camera is 48x64 but /cam images are 96x128 (HxW)"), now=0.5)
    level, message, values = health.status(now=1.0)
    assert level == WARN and "1 in a row" in message and dict(values)["skipped image size"] == "1"
    counts.published += 4
    health.published(0.0421)
    level, _, values = health.status(now=3.0)
    assert level == OK and dict(values)["rate Hz"] == "2.00" and dict(values)["last latency ms"] == "42.1"

"""Stamp pairing and the one-slot queue: which image meets which scan, which pairs are stale."""

from __future__ import annotations

import threading

import pytest
from msdpn_ros.pairing import WAITING_IMAGES, LatestPair, Pair, PairCounts, StampPairer


def pairer(slop: float = 0.0125) -> StampPairer:
    return StampPairer(slop, PairCounts())


def test_an_image_pairs_with_the_nearest_buffered_scan_within_slop() -> None:
    p = pairer()
    for t in (0.000, 0.025, 0.050):
        assert p.add_scan(t, f"scan@{t}") == []
    pair = p.add_image(0.029, "image")
    assert pair == Pair("image", "scan@0.025", 0.029, 0.025)
    assert p.add_image(0.070, "late") is None  # 20 ms from the last scan: it waits
    assert p.counts.pairs == 1 and p.counts.unpaired == 0


def test_an_image_waits_for_a_scan_after_it() -> None:
    p = pairer()
    p.add_scan(0.0, "s0")
    assert p.add_image(0.022, "image") is None  # 22 ms after s0: not within 12.5 ms
    (pair,) = p.add_scan(0.025, "s1")  # 3 ms after the image
    assert (pair.image, pair.scan, pair.scan_stamp) == ("image", "s1", 0.025)
    assert p.add_scan(0.050, "s2") == []  # paired once


def test_an_image_no_scan_can_reach_is_unpaired() -> None:
    p = pairer()
    assert p.add_image(0.0, "a") is None
    assert p.add_scan(0.020, "s") == []  # later than 0.0 + slop: "a" has no scan within slop
    assert p.counts.unpaired == 1
    assert p.add_image(0.001, "b") is None  # the newest scan is already past its slop
    assert p.counts.unpaired == 2 and p.counts.images == 2 and p.counts.pairs == 0


def test_waiting_images_beyond_the_limit_are_stale() -> None:
    p = pairer()
    for i in range(WAITING_IMAGES + 2):
        assert p.add_image(i * 1e-3, i) is None
    assert p.counts.stale == 2 and p.counts.last_stale == pytest.approx(1e-3)
    pairs = p.add_scan(WAITING_IMAGES * 1e-3, "s")
    assert [q.image for q in pairs] == list(range(2, WAITING_IMAGES + 2))


def test_the_latest_pair_wins_and_stale_pairs_are_counted() -> None:
    counts = PairCounts()
    queue = LatestPair(counts)
    assert queue.take(timeout=0.0) is None
    for t in (1.0, 2.0, 3.0):
        queue.put(Pair(f"i{t}", "s", t, t))
    assert queue.take(timeout=0.0).image == "i3.0"  # 1.0 and 2.0 were replaced before the model came
    assert counts.stale == 2 and counts.last_stale == 2.0 and counts.processed == 1
    queue.put(Pair("old", "s", 2.5, 2.5))  # older than the last taken: out of order
    assert counts.stale == 3 and queue.take(timeout=0.0) is None
    queue.put(Pair("new", "s", 4.0, 4.0))
    queue.put(Pair("dup", "s", 4.0, 4.0))  # no newer than the one waiting
    assert queue.take(timeout=0.0).image == "new" and counts.stale == 4


def test_take_waits_for_a_put_from_another_thread() -> None:
    queue = LatestPair(PairCounts())
    timer = threading.Timer(0.05, queue.put, [Pair("i", "s", 1.0, 1.0)])
    timer.start()
    try:
        assert queue.take(timeout=10.0).image == "i"
    finally:
        timer.join()


def test_summary_names_every_count() -> None:
    c = PairCounts(images=3, scans=4, pairs=2, unpaired=1, stale=1, processed=1, uncalibrated=0, published=1)
    assert c.summary() == "images 3, scans 4, pairs 2, published 1, stale 1, unpaired 1, uncalibrated 0"

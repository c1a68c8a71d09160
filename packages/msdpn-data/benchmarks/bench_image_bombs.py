"""Peak memory of ``convert rosbag`` on a recording with a PNG bomb among its frames.

The bomb (:mod:`msdpn_data.testing.image_bombs`): about 220 KB declaring 15000x15000 grey pixels,
675 MB once decoded to colour. The recording: the committed real Hokuyo excerpt's 24 scans, each
with a 640x480 PNG colour image; in the bombed one, image 3 is the bomb. Each conversion runs in
a process of its own, whose peak resident memory (``ru_maxrss``, from ``os.wait4``) is stored
in ``extra_info`` beside that of the recording without the bomb. The bomb's frame, skipped from
its header, may add at most 5% of the bomb's decoded size (decoding it adds all of it).

``pytest packages/msdpn-data/benchmarks/bench_image_bombs.py --benchmark-enable`` times the
bombed conversion too.
"""

from __future__ import annotations

import os
import subprocess
import sys
from pathlib import Path

from msdpn_data.testing import bags as fr
from msdpn_data.testing.image_bombs import BOMB_SIZE, bombed_bag, bombs

REAL_EXCERPT = Path(__file__).parents[1] / "tests" / "data" / fr.HOKUYO_EXCERPT
SCENE = fr.Scene(width=640, height=480)
#: The bomb decoded to colour, bytes: what ``cv2.imdecode`` would allocate for it.
DECODED = BOMB_SIZE[0] * BOMB_SIZE[1] * 3


def peak_rss_convert(bag: Path, rig: Path, out: Path) -> tuple[int, str]:
    """Convert ``bag`` to ``out`` in a new process; its peak resident memory (bytes) and output."""
    log = out.with_suffix(".log")
    with open(log, "w") as fh:
        proc = subprocess.Popen([sys.executable, "-m", "msdpn_data.cli", "convert", "rosbag", str(bag), "--out",
                                 str(out), "--rig", str(rig), "--scan-topic", "right_scan", "--no-progress"],
                                stdout=fh, stderr=subprocess.STDOUT)
        _, status, usage = os.wait4(proc.pid, 0)
    proc.returncode = os.waitstatus_to_exitcode(status)
    assert proc.returncode == 0, log.read_text()
    return usage.ru_maxrss * 1024, log.read_text()  # Linux gives KiB


def test_a_png_bomb_costs_no_decoded_frame(benchmark, tmp_path: Path) -> None:  # noqa: ANN001
    clean, bombed = tmp_path / "clean.bag", tmp_path / "bombed.bag"
    bombed_bag(clean, REAL_EXCERPT, SCENE, {})
    _, rig = bombed_bag(bombed, REAL_EXCERPT, SCENE, {3: "png"})
    base, _ = peak_rss_convert(clean, rig, tmp_path / "clean.h5")
    peak, text = benchmark.pedantic(peak_rss_convert, (bombed, rig, tmp_path / "bombed.h5"), rounds=1, iterations=1)
    assert "1 skipped (image size: 1)" in text, text
    extra = peak - base
    benchmark.extra_info.update(peak_rss_mib=round(peak / 2**20, 1), clean_peak_rss_mib=round(base / 2**20, 1),
                                extra_mib=round(extra / 2**20, 1), decoded_bomb_mib=round(DECODED / 2**20, 1),
                                bomb_kib=round(len(bombs()["png"]) / 1024, 1))
    print(f"\nconvert rosbag peak RSS {peak / 2**20:.0f} MiB with the PNG bomb, {base / 2**20:.0f} MiB without: "
          f"{extra / 2**20:+.1f} MiB, the bomb decoded {DECODED / 2**20:.0f} MiB")
    assert extra < 0.05 * DECODED, benchmark.extra_info

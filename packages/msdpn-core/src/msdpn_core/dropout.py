"""Scan dropout (the paper's Fig. 5 study) and angular decimation (a coarser sensor).

Both are deterministic: dropout draws from ``numpy.random.default_rng(seed)`` only, so one
``(scan, keep_ratio, seed)`` always gives the same beams on every machine and numpy version that
keeps the PCG64 stream. See docs/concepts/dropout.md.
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np

from msdpn_core.errors import GeometryError
from msdpn_core.scan import LaserScan


def random_beam_dropout(scan: LaserScan, keep_ratio: float, seed: int | Sequence[int]) -> LaserScan:
    """Keep a random subset of the valid beams; the dropped ones become NaN.

    Exactly ``round(keep_ratio * n_valid)`` valid beams are kept (Python's ``round``: halves go
    to even), chosen uniformly without replacement. Beams that were already invalid keep their
    original value; the beam layout (count, angles) is unchanged.

    Args:
        scan: the scan.
        keep_ratio: fraction of valid beams to keep, in ``[0, 1]``.
        seed: a non-negative integer, or a sequence of them (``numpy.random.SeedSequence``
            entropy, e.g. ``(view seed, frame index)``).

    Returns:
        A new scan with the same geometry.
    """
    if not (0.0 <= keep_ratio <= 1.0):
        raise GeometryError(f"keep_ratio must be in [0, 1], got {keep_ratio}")
    entropy = [seed] if isinstance(seed, (int, np.integer)) else seed
    if not isinstance(entropy, (list, tuple)) or not entropy or not all(
        isinstance(e, (int, np.integer)) and not isinstance(e, bool) and e >= 0 for e in entropy
    ):
        raise GeometryError(f"seed must be a non-negative integer or a sequence of them, got {seed!r}")
    valid = np.flatnonzero(scan.valid)
    n_keep = round(keep_ratio * valid.size)
    if n_keep == valid.size:
        return scan
    rng = np.random.default_rng([int(e) for e in entropy])  # [seed] seeds as seed does
    dropped = rng.permutation(valid)[n_keep:]
    ranges = scan.ranges.copy()
    ranges[dropped] = np.nan
    return scan.with_ranges(ranges)


def decimate_scan(scan: LaserScan, target_increment: float) -> LaserScan:
    """Emulate a coarser sensor by keeping every ``k``-th beam, starting with beam 0.

    ``k = round(|target_increment| / |angle_increment|)``; the new increment is exactly
    ``k * angle_increment`` (so a target that is not a multiple of the increment is rounded
    to the nearest multiple). Example: a 0.25 deg Hokuyo UST-20LX with target 1.0 deg keeps
    beams 0, 4, 8, ... at a 1.0 deg spacing, like an LDS-01.

    Args:
        scan: the scan.
        target_increment: the coarser sensor's angular step, radians.

    Returns:
        The decimated scan: ``ceil(N / k)`` beams, same ``angle_min`` and range limits.
    """
    if not (np.isfinite(target_increment) and target_increment != 0):
        raise GeometryError(f"target_increment must be finite and non-zero, got {target_increment}")
    k = round(abs(target_increment) / abs(scan.angle_increment))
    if k < 1:
        raise GeometryError(
            f"target increment {np.rad2deg(abs(target_increment)):.4g} deg is finer than the "
            f"scan's {np.rad2deg(abs(scan.angle_increment)):.4g} deg; decimation only coarsens"
        )
    return LaserScan(
        scan.ranges[::k].copy(),
        scan.angle_min,
        k * scan.angle_increment,
        scan.range_min,
        scan.range_max,
    )

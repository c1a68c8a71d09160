"""The size of a PNG or a JPEG from its header, without decoding a pixel.

A compressed image's size is what decoding it costs (a 200 KB PNG can hold 15000x15000 pixels),
so it is read before the image is decoded: from PNG's IHDR chunk (the first, at byte 8), or
from JPEG's SOFn marker (after the APPn, DQT and DHT segments, each skipped by its length). Our
own parser of the two layouts (the PNG and JPEG specifications), rather than a library that
opens the image: it reads nothing but these bytes, and needs no other dependency.
"""

from __future__ import annotations

from typing import Any

PNG_SIGNATURE = b"\x89PNG\r\n\x1a\n"
JPEG_SOI = b"\xff\xd8"
#: The start-of-frame markers (SOF0-SOF15 but DHT C4, JPG C8 and DAC CC), which hold the size.
_SOF = frozenset(range(0xC0, 0xD0)) - {0xC4, 0xC8, 0xCC}
#: Markers that stand alone, without a length: TEM, RST0-RST7.
_BARE = frozenset({0x01, *range(0xD0, 0xD8)})


def compressed_size(data: Any) -> tuple[int, int] | None:
    """``(H, W)`` pixels that the PNG or JPEG ``data`` (bytes, or a uint8 array) declares;
    ``None`` when it is neither, or its header ends or is broken before the size."""
    buf = memoryview(data).cast("B")
    if bytes(buf[:8]) == PNG_SIGNATURE:
        if bytes(buf[12:16]) != b"IHDR" or len(buf) < 24:
            return None
        return int.from_bytes(buf[20:24], "big"), int.from_bytes(buf[16:20], "big")
    if bytes(buf[:2]) == JPEG_SOI:
        return _jpeg_size(buf)
    return None


def _jpeg_size(buf: memoryview) -> tuple[int, int] | None:
    """The size in the first SOFn of a JPEG, reading from segment to segment."""
    pos, end = 2, len(buf)
    while pos + 4 <= end:
        if buf[pos] != 0xFF:
            return None
        marker = buf[pos + 1]
        if marker == 0xFF:  # a fill byte before the marker
            pos += 1
            continue
        if marker in _BARE:
            pos += 2
            continue
        if marker in (0xD8, 0xD9, 0xDA):  # another start, the end, or the scan: no frame header before it
            return None
        length = int.from_bytes(buf[pos + 2 : pos + 4], "big")
        if marker in _SOF:
            if length < 7 or pos + 9 > end:
                return None
            return int.from_bytes(buf[pos + 5 : pos + 7], "big"), int.from_bytes(buf[pos + 7 : pos + 9], "big")
        if length < 2:
            return None
        pos += 2 + length
    return None

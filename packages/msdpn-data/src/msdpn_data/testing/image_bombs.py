"""Small compressed images that decode to huge ones, as a stranger's recording could hold them.

:func:`png_bomb` is a valid 8-bit grey PNG of zeros (deflate's best ratio: 15000x15000 pixels in
about 220 KB); :func:`jpeg_bomb` a baseline grey JPEG whose Huffman tables have one 1-bit code
each, so that every 8x8 block costs two zero bits, its scan cut short where asked (a decoder
fills the rest: 15000x15000 in 200 KB). Both decode, with OpenCV, to their declared size.
"""

from __future__ import annotations

import functools
import struct
import zlib
from pathlib import Path

from msdpn_data.testing import bags as fr

#: The size the tests' bombs declare, ``(H, W)``: 675 MB once decoded to colour.
BOMB_SIZE = (15000, 15000)
#: Where :func:`bombed_bag` puts the bombs among a recording's PNG images: image number -> format.
BOMBED = {3: "png", 5: "jpeg"}


@functools.cache
def bombs() -> dict[str, bytes]:
    """The tests' bombs, by CompressedImage format: a PNG (about 220 KB) and a JPEG (200 KB)
    of :data:`BOMB_SIZE`, made once per process."""
    return {"png": png_bomb(*BOMB_SIZE), "jpeg": jpeg_bomb(*BOMB_SIZE, 200_000)}


def png_bomb(height: int, width: int) -> bytes:
    """A ``height`` x ``width`` 8-bit grey PNG, every pixel 0."""
    def chunk(kind: bytes, body: bytes) -> bytes:
        return struct.pack(">I", len(body)) + kind + body + struct.pack(">I", zlib.crc32(kind + body))

    z = zlib.compressobj(1, zlib.DEFLATED, 15, 9, zlib.Z_RLE)  # as small as level 9, far faster
    rows = bytes(width + 1) * 256  # each row: filter type 0, then its pixels
    idat = [z.compress(rows) for _ in range(height // 256)]
    idat += [z.compress(bytes(width + 1) * (height % 256)), z.flush()]
    ihdr = struct.pack(">IIBBBBB", width, height, 8, 0, 0, 0, 0)  # 8 bits, grey, deflate, no interlace
    return b"\x89PNG\r\n\x1a\n" + chunk(b"IHDR", ihdr) + chunk(b"IDAT", b"".join(idat)) + chunk(b"IEND", b"")


def jpeg_bomb(height: int, width: int, scan_bytes: int | None = None) -> bytes:
    """A ``height`` x ``width`` grey baseline JPEG, every pixel mid-grey; ``scan_bytes``: its
    entropy-coded data cut to that many bytes (``None``: whole)."""
    def segment(marker: int, body: bytes) -> bytes:
        return bytes([0xFF, marker]) + struct.pack(">H", len(body) + 2) + body

    blocks = -(-height // 8) * -(-width // 8)
    scan = bytes(-(-blocks * 2 // 8))  # per block: DC difference 0 ("0"), end of block ("0")
    if scan_bytes is not None:
        scan = scan[:scan_bytes]
    one_code = bytes([1] + [0] * 15) + b"\x00"  # one code of 1 bit, for symbol 0
    return (b"\xff\xd8" + segment(0xDB, b"\x00" + b"\x01" * 64)
            + segment(0xC0, struct.pack(">BHHB", 8, height, width, 1) + b"\x01\x11\x00")
            + segment(0xC4, b"\x00" + one_code) + segment(0xC4, b"\x10" + one_code)
            + segment(0xDA, b"\x01\x01\x00\x00\x3f\x00") + scan + b"\xff\xd9")


def bombed_bag(path: Path, real: Path, scene: fr.Scene, bombed: dict[int, str] = BOMBED) -> tuple[list, Path]:
    """A :func:`~msdpn_data.testing.bags.bag_around_real_scans` bag of PNG images at ``path``,
    the images ``bombed`` (number -> format) :func:`bombs`, and its rig file beside it
    (``rig.yaml``); returns the real scans and the rig file."""
    scans = fr.bag_around_real_scans(path, real, scene, color="png",
                                     replace={k: (fmt, bombs()[fmt]) for k, fmt in bombed.items()})
    return scans, fr.real_scans_rig(path.with_name("rig.yaml"), scans, scene)

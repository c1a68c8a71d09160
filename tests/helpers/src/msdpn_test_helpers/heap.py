"""What glibc's malloc holds, for tests of :func:`msdpn_data.loading.keep_freed_memory`."""

from __future__ import annotations

import ctypes
import ctypes.util


class _Mallinfo2(ctypes.Structure):  # glibc's struct mallinfo2 (2.33 and later)
    _fields_ = [(name, ctypes.c_size_t) for name in (
        "arena", "ordblks", "smblks", "hblks", "hblkhd", "usmblks", "fsmblks", "uordblks",
        "fordblks", "keepcost")]  # fmt: skip


def heap_mib() -> tuple[int, int]:
    """MiB in blocks glibc mapped on their own (each unmapped when freed), and MiB of its main
    heap (kept across frees, up to the trim threshold)."""
    libc = ctypes.CDLL(ctypes.util.find_library("c"))
    libc.mallinfo2.restype = _Mallinfo2
    info = libc.mallinfo2()
    return info.hblkhd >> 20, info.arena >> 20

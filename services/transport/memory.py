"""What the C allocator holds, for the heartbeats: memory in use and kept free (glibc).

A process's resident memory (RSS) can rise while its Python objects do not (``python_blocks``
in every Status stays flat): large buffers (numpy arrays, Zenoh's and viser's native memory)
or memory the allocator keeps after it was freed (fragmentation of its per-thread arenas).
:func:`allocator_kb` tells the two apart with glibc's ``mallinfo2`` (glibc 2.33 and later; the
sums over all arenas): ``malloc_in_use_kb`` (bytes handed out: ``uordblks`` plus the
``mmap``-ed large blocks ``hblkhd``) and ``malloc_free_kb`` (``fordblks``: freed, still held).
Elsewhere (musl, macOS) it gives nothing.

:func:`release_free_memory` hands what the allocator keeps back to the system (glibc's
``malloc_trim(0)``, which since glibc 2.8 releases the free pages inside every arena, not only
the top of the main heap). The dashboard calls it every minute: in a 30-minute soak its
``malloc_free_kb`` grew from 22 to 38 MB, with its RSS, while the memory in use and its Python
objects stayed flat (docs/benchmarks.md, "Soak").
"""

from __future__ import annotations

import ctypes
from collections.abc import Callable
from typing import Any

__all__ = ["allocator_kb", "release_free_memory"]


class _Mallinfo2(ctypes.Structure):
    """glibc's ``struct mallinfo2`` (malloc.h), every field a size_t [B]."""

    _fields_ = [
        (name, ctypes.c_size_t)
        for name in (
            "arena",
            "ordblks",
            "smblks",
            "hblks",
            "hblkhd",
            "usmblks",
            "fsmblks",
            "uordblks",
            "fordblks",
            "keepcost",
        )
    ]


def _libc(name: str, restype: Any, argtypes: list[Any]) -> Callable[..., Any] | None:
    """The C library's function ``name`` typed for ctypes, or None where it has none."""
    try:
        function = getattr(ctypes.CDLL(None), name)
    except (AttributeError, OSError):
        return None
    function.restype, function.argtypes = restype, argtypes
    return function


_MALLINFO2 = _libc("mallinfo2", _Mallinfo2, [])
_MALLOC_TRIM = _libc("malloc_trim", ctypes.c_int, [ctypes.c_size_t])


def allocator_kb() -> dict[str, int]:
    """``{"malloc_in_use_kb": ..., "malloc_free_kb": ...}`` of this process [kB], or ``{}``
    where glibc's ``mallinfo2`` is missing. Cheap (microseconds; it walks the arenas)."""
    if _MALLINFO2 is None:
        return {}
    info = _MALLINFO2()
    return {
        "malloc_in_use_kb": (info.uordblks + info.hblkhd) // 1024,
        "malloc_free_kb": info.fordblks // 1024,
    }


def release_free_memory() -> bool:
    """Return the allocator's free pages to the system (glibc ``malloc_trim(0)``): True when
    some memory was released, False when none was or the C library has no such call. It locks
    each arena in turn while it walks it (a few milliseconds for a heap of tens of MB)."""
    return bool(_MALLOC_TRIM(0)) if _MALLOC_TRIM is not None else False

"""The C allocator's figures in the heartbeats and the dashboard's release of freed memory
(glibc: this machine, the images)."""

from __future__ import annotations

from pathlib import Path

from services.transport.memory import allocator_kb, release_free_memory


def _rss_kb() -> int:
    for line in Path("/proc/self/status").read_text().splitlines():
        if line.startswith("VmRSS:"):
            return int(line.split()[1])
    raise AssertionError("no VmRSS")


def test_freed_memory_is_counted_as_free_and_released_to_the_system() -> None:
    """80 MB of 4 kB buffers (from the allocator's heaps, below its mmap threshold), all but
    every 100th freed: the allocator keeps the freed pages (malloc_free_kb rises, and so stays
    the resident memory) until release_free_memory hands them back (the resident memory
    falls; the allocator still counts the chunks free, only their pages are returned)."""
    buffers = [bytes(4000) for _ in range(20_000)]
    allocated = allocator_kb()  # measured after the allocation: free chunks it reused do not count
    held = buffers[::100]
    del buffers
    kept, rss_kept = allocator_kb(), _rss_kb()
    assert kept["malloc_free_kb"] - allocated["malloc_free_kb"] > 30_000  # most of the 80 MB
    assert release_free_memory()
    assert _rss_kb() < rss_kept - 30_000
    assert len(held) == 200

"""Measured in a fresh process by ``test_process_memory``: how much of a run of large freed blocks
stays resident after ``process_memory.tune_allocator()``.

Usage: ``python allocator_probe.py BLOCKS BLOCK_BYTES MIDDLE_BYTES``; prints the MiB still resident
of the ``BLOCKS`` x ``BLOCK_BYTES`` freed. Why a process of its own: the allocator's thresholds are
process-wide and move with the first large free, so the measurement needs a process that has done
nothing else.
"""

from __future__ import annotations

import os
import sys

from prophec_msgs_py.ros import process_memory

MIB = 2**20


def resident_bytes() -> int:
    """This process's resident set (bytes), from /proc/self/statm."""
    with open("/proc/self/statm", encoding="ascii") as statm:
        return int(statm.read().split()[1]) * os.sysconf("SC_PAGE_SIZE")


def main(blocks: int, block_bytes: int, middle_bytes: int) -> float:
    """MiB resident after ``blocks`` large blocks, each followed by a live small block, are freed."""
    assert process_memory.tune_allocator()
    first = bytearray(block_bytes)
    del first  # one block freed first: glibc's dynamic threshold would rise above it
    start = resident_bytes()
    large, keep = [], []
    for _ in range(blocks):
        large.append(bytearray(block_bytes))
        keep.append(bytearray(middle_bytes))  # live malloc blocks between the large ones
    del large
    return (resident_bytes() - start) / MIB


if __name__ == "__main__":
    sys.stdout.write(f"{main(*(int(a) for a in sys.argv[1:4]))}\n")

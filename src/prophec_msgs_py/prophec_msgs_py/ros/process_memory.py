"""What a node process keeps after large messages, and the settings that let it go (applied by
``adapter.run_node`` before rclpy starts).

Why: a node that took fifty valid 4 MiB scene-graph snapshots of an episode it never ran (the flood
of ``prophec_sim.hardening.flood``) kept none of them, yet stayed at about 230 MiB instead of
about 100 MiB. Three holders, measured with ``/proc/<pid>/smaps`` after the flood:

1. **Fast DDS reader payload pools.** The rmw gives every reader the ``PREALLOCATED_WITH_REALLOC``
   history memory policy: each buffer a reader grew for a sample stays for good (depth x 4 MiB per
   scene-graph reader). The shipped profile (``fastdds_profiles.xml``) gives readers ``DYNAMIC``
   memory (a buffer is freed once the node took its sample) and writers the rmw's default; it is
   used through ``FASTRTPS_DEFAULT_PROFILES_FILE`` with ``RMW_FASTRTPS_USE_QOS_FROM_XML=1``, unless
   the operator set either variable (their profile then wins, untouched).
2. **glibc's dynamic mmap threshold.** Freeing one mmapped 4 MiB block raises glibc's threshold to
   4 MiB, so later payload strings come from the heap, where freed memory mostly stays resident. A
   fixed threshold (``LARGE_BLOCK_BYTES``) keeps every large block mmapped: freed, it returns to the
   system at once.
3. **Per-thread malloc arenas** (the executor thread, the decision worker, Fast DDS's receive
   threads), each keeping its own free memory: capped at ``MALLOC_ARENAS``.

Measured after the flood with both (``python -m prophec_sim.hardening.flood``): planner about
137 MiB, executor about 119 MiB. Without glibc (another C library) the allocator settings are skipped
and said so; the DDS profile applies everywhere.
"""

from __future__ import annotations

import ctypes
import ctypes.util
import functools
import os
from collections.abc import MutableMapping
from pathlib import Path

#: The Fast DDS profile file shipped beside this module.
PROFILE_FILE = Path(__file__).with_name("fastdds_profiles.xml")
#: Environment variables that make the rmw read ``PROFILE_FILE``.
PROFILES_VARIABLE = "FASTRTPS_DEFAULT_PROFILES_FILE"
QOS_FROM_XML_VARIABLE = "RMW_FASTRTPS_USE_QOS_FROM_XML"
#: Blocks from this size on are mmapped by glibc and returned to the system when freed (bytes): well
#: under the smallest large payload (a 512 KiB goal), above what Python's own allocator asks for.
LARGE_BLOCK_BYTES = 256 * 1024
#: glibc malloc arenas a node process may use (threads share them beyond that).
MALLOC_ARENAS = 2
#: ``mallopt`` parameter numbers (glibc ``malloc.h``).
M_MMAP_THRESHOLD = -3
M_ARENA_MAX = -8


@functools.cache
def _glibc() -> ctypes.CDLL | None:
    """The C library when it is glibc (it has ``mallopt``), else None."""
    name = ctypes.util.find_library("c")
    if name is None:
        return None
    try:
        libc = ctypes.CDLL(name)
    except OSError:
        return None
    if not all(hasattr(libc, symbol) for symbol in ("gnu_get_libc_version", "mallopt")):
        return None
    return libc


def use_memory_profile(environ: MutableMapping[str, str] = os.environ) -> bool:
    """Point the rmw at ``PROFILE_FILE`` unless the operator configured Fast DDS profiles already;
    True when the shipped profile is used. Call before rclpy starts (the rmw reads it at init)."""
    if PROFILES_VARIABLE in environ or QOS_FROM_XML_VARIABLE in environ:
        return False
    environ[PROFILES_VARIABLE] = str(PROFILE_FILE)
    environ[QOS_FROM_XML_VARIABLE] = "1"
    return True


def tune_allocator() -> bool:
    """Fixed mmap threshold and capped arenas (glibc only; call before threads start); True when set."""
    libc = _glibc()
    if libc is None:
        return False
    return bool(libc.mallopt(M_MMAP_THRESHOLD, LARGE_BLOCK_BYTES)) and bool(libc.mallopt(M_ARENA_MAX, MALLOC_ARENAS))


def configure_process(environ: MutableMapping[str, str] = os.environ) -> list[str]:
    """Apply both settings; what was done, one phrase each (``run_node`` logs them)."""
    done = []
    done.append(f"Fast DDS profile {PROFILE_FILE.name}" if use_memory_profile(environ)
                else f"Fast DDS profiles of the environment ({PROFILES_VARIABLE}/{QOS_FROM_XML_VARIABLE} set)")
    done.append(f"malloc: mmap threshold {LARGE_BLOCK_BYTES // 1024} KiB, {MALLOC_ARENAS} arenas" if tune_allocator()
                else "malloc settings skipped (not glibc)")
    return done

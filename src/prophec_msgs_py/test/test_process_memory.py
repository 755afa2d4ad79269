"""The node processes' memory settings (``prophec_msgs_py.ros.process_memory``): the shipped Fast DDS
profile and when it is used, and the glibc allocator settings that hand large freed blocks back."""

from __future__ import annotations

import subprocess
import sys
import xml.etree.ElementTree as ET
from pathlib import Path

import pytest

from prophec_msgs_py.ros import process_memory

#: The script measured in a fresh process.
PROBE = Path(__file__).with_name("allocator_probe.py")
#: Namespace of Fast DDS XML profiles.
FASTDDS_NS = "{http://www.eprosima.com/XMLSchemas/fastRTPS_Profiles}"
#: Blocks the allocator test frees (count x bytes: above the mmap threshold, as a 4 MiB snapshot).
BLOCKS, BLOCK_BYTES = 32, 4 * 1024 * 1024
#: Bytes of the live blocks between them (malloc's, below the mmap threshold).
MIDDLE_BYTES = 4096
#: Resident memory the allocator test may keep of the 128 MiB it freed (MiB).
KEPT_LIMIT_MIB = 16


def test_the_profile_gives_readers_dynamic_memory_and_writers_the_rmw_default() -> None:
    root = ET.parse(process_memory.PROFILE_FILE).getroot()
    reader = root.find(f"{FASTDDS_NS}data_reader")
    writer = root.find(f"{FASTDDS_NS}data_writer")
    assert reader is not None and writer is not None
    assert reader.get("is_default_profile") == "true" and writer.get("is_default_profile") == "true"
    assert reader.findtext(f"{FASTDDS_NS}historyMemoryPolicy") == "DYNAMIC"
    assert writer.findtext(f"{FASTDDS_NS}historyMemoryPolicy") == "PREALLOCATED_WITH_REALLOC"


def test_the_profile_is_used_unless_the_operator_configured_fast_dds() -> None:
    environ: dict[str, str] = {}
    assert process_memory.use_memory_profile(environ)
    assert environ == {process_memory.PROFILES_VARIABLE: str(process_memory.PROFILE_FILE),
                       process_memory.QOS_FROM_XML_VARIABLE: "1"}
    for variable in (process_memory.PROFILES_VARIABLE, process_memory.QOS_FROM_XML_VARIABLE):
        theirs = {variable: "/etc/their_profile.xml"}
        assert not process_memory.use_memory_profile(theirs)
        assert theirs == {variable: "/etc/their_profile.xml"}  # untouched


@pytest.mark.skipif(process_memory._glibc() is None, reason="allocator settings are glibc's")
def test_large_blocks_freed_after_the_settings_return_to_the_system() -> None:
    """In a fresh process: 4 MiB blocks (a snapshot's payload) allocated between live smaller blocks
    and freed leave at most ``KEPT_LIMIT_MIB`` resident. With glibc's default dynamic threshold the
    first freed block moves the threshold above 4 MiB, later blocks come from the heap, and their
    memory stays resident behind the live blocks."""
    out = subprocess.run([sys.executable, str(PROBE), str(BLOCKS), str(BLOCK_BYTES), str(MIDDLE_BYTES)],
                         capture_output=True, text=True, timeout=120, check=True)
    assert float(out.stdout.strip()) < KEPT_LIMIT_MIB, out.stdout


def test_configure_process_says_what_it_did() -> None:
    done = process_memory.configure_process({process_memory.PROFILES_VARIABLE: "theirs.xml"})
    assert len(done) == 2 and "of the environment" in done[0]

"""MCAP storage written the way Jazzy's rosbag2 (``rosbag2_storage_mcap`` + ``SequentialWriter``) writes it.

Why: ``rosbags`` 0.11.9 writes a valid bag that differs from rosbag2's in what ``ros2 bag`` relies on:

- the storage file is ``<bag>.mcap``; rosbag2 writes ``<bag>_0.mcap``, and ``ros2 bag reindex`` (the
  normal recovery of a killed recording) only finds files matching ``STORAGE_FILE_PATTERN``;
- each MCAP channel carries ``offered_qos_profiles`` only; rosbag2 adds ``topic_type_hash``;
- the ``rosbag2`` metadata record is written at close only; rosbag2 writes it at open too (its
  ``init_metadata`` then ``update_metadata``), so a killed recording still says what it is;
- ``ros_distro`` is ``rosbags``; here ``jazzy``.

``rosbag2_storage_class`` returns a subclass of rosbags' ``McapWriter`` that fixes these (it uses the
pinned rosbags internals: ``bio``, ``schemas``, ``channels``, ``channel_stats``, ``chunk``), plugged
into one ``Writer`` instance by ``prophec_sim.bags.storage.BagWriter``. No rclpy here.
"""

from __future__ import annotations

import re
import struct
from io import BytesIO
from pathlib import Path
from typing import Any

#: ``ros_distro`` written into the bag metadata.
ROS_DISTRO = "jazzy"
#: What rosbag2_cpp's Reindexer accepts as a storage file name (``regex_bag_pattern_``).
STORAGE_FILE_PATTERN = re.compile(r".+_(\d+)\.([a-zA-Z0-9])+")
#: Index of the first (here: only) storage file of a bag.
FIRST_FILE_INDEX = 0
#: MCAP record opcode of a metadata record, and the name/key rosbag2 uses.
MCAP_METADATA_OPCODE = 0x0C
ROSBAG2_METADATA_NAME = "rosbag2"
SERIALIZED_METADATA_KEY = "serialized_metadata"
#: Channel metadata keys rosbag2 writes.
QOS_KEY = "offered_qos_profiles"
TYPE_HASH_KEY = "topic_type_hash"
#: What rosbags writes as ros_distro (replaced by ``ROS_DISTRO``).
ROSBAGS_DISTRO_LINE = "ros_distro: rosbags"


def storage_file_name(bag: Path, index: int = FIRST_FILE_INDEX) -> str:
    """``<bag>_<index>.mcap``, the name rosbag2 gives a bag's storage files."""
    return f"{bag.name}_{index}.mcap"


def reindex_files(bag: Path) -> list[Path]:
    """The storage files ``ros2 bag reindex`` would find in folder ``bag``: names matching
    ``STORAGE_FILE_PATTERN``, sorted by their number (rosbag2_cpp ``Reindexer::get_bag_files``)."""
    found = []
    for entry in Path(bag).iterdir():
        match = STORAGE_FILE_PATTERN.fullmatch(entry.name)
        if match and entry.is_file():
            found.append((int(match.group(1)), entry))
    return [path for _, path in sorted(found)]


def opening_metadata(bag: Path, file_name: str, version: int) -> str:
    """The metadata rosbag2 knows when a bag opens (no topics, no messages yet), as YAML text."""
    return "\n".join([
        f"version: {version}",
        "storage_identifier: mcap",
        "relative_file_paths:",
        f"- {file_name}",
        "duration:",
        "  nanoseconds: 0",
        "starting_time:",
        "  nanoseconds_since_epoch: 0",
        "message_count: 0",
        "topics_with_message_count: []",
        "compression_format: ''",
        "compression_mode: ''",
        "files: []",
        "custom_data: {}",
        f"ros_distro: {ROS_DISTRO}",
    ])


def with_ros_distro(metadata_text: str) -> str:
    """``metadata_text`` (rosbags' YAML) naming ``ROS_DISTRO``; ``ValueError`` when the line is not there."""
    if ROSBAGS_DISTRO_LINE not in metadata_text:
        raise ValueError(f"no {ROSBAGS_DISTRO_LINE!r} line in the bag metadata (rosbags version changed?)")
    return metadata_text.replace(ROSBAGS_DISTRO_LINE, f"ros_distro: {ROS_DISTRO}")


def rosbag2_storage_class(version: int) -> type:
    """A rosbags ``McapWriter`` subclass writing rosbag2's file name, channel metadata and metadata records."""
    from rosbags.rosbag2.storage_mcap import (
        Channel,
        McapWriter,
        write_channel,
        write_record,
        write_string,
        write_uint32,
    )

    def metadata_record(bio: Any, text: str) -> None:
        record = BytesIO()
        write_string(record, ROSBAG2_METADATA_NAME)
        entries = BytesIO()
        write_string(entries, SERIALIZED_METADATA_KEY)
        write_string(entries, text)
        write_uint32(record, entries.tell())
        record.write(entries.getbuffer())
        write_record(bio, MCAP_METADATA_OPCODE, record)

    class Rosbag2McapWriter(McapWriter):  # type: ignore[misc]
        def __init__(self, path: Path, compression: Any) -> None:
            super().__init__(path, compression)
            target = path / storage_file_name(path)
            self.path.rename(target)  # the open handle follows the file
            self.path = target
            metadata_record(self.bio, opening_metadata(path, target.name, version))
            self.bio.flush()

        def add_connection(self, connection: Any, offered_qos_profiles: str) -> None:
            metadata = BytesIO()
            for key, value in ((QOS_KEY, offered_qos_profiles), (TYPE_HASH_KEY, connection.digest or "")):
                write_string(metadata, key)
                write_string(metadata, value)
            self.channels.append(Channel(connection.id, connection.msgtype, connection.topic,
                                         connection.ext.serialization_format, metadata.getvalue()))
            self.channel_stats[connection.id] = 0
            write_channel(self.chunk.bio, self.channels[-1], self.schemas)

        def close(self, version: int, metadata: str) -> None:
            super().close(version, with_ros_distro(metadata))

    return Rosbag2McapWriter


def storage_facts(file: Path) -> tuple[list[str], dict[str, dict[str, str]]]:
    """The ``rosbag2`` metadata records (serialized YAML, in file order) and each topic's channel
    metadata found in an MCAP file, complete or truncated (records up to the first damaged one)."""
    from mcap.exceptions import McapError
    from mcap.records import Channel, Metadata
    from mcap.stream_reader import StreamReader

    records: list[str] = []
    channels: dict[str, dict[str, str]] = {}
    with Path(file).open("rb") as handle:
        try:
            for record in StreamReader(handle, emit_chunks=False).records:
                if isinstance(record, Metadata) and record.name == ROSBAG2_METADATA_NAME:
                    records.append(record.metadata.get(SERIALIZED_METADATA_KEY, ""))
                elif isinstance(record, Channel):
                    channels.setdefault(record.topic, dict(record.metadata))
        except (McapError, EOFError, ValueError, OSError, struct.error):
            pass  # a killed writer's last chunk: what came before it is what a reindex sees
    return records, channels


#: History depth ``ros2 bag play`` gives its publishers unless a QoS override file says otherwise.
ROSBAG2_PLAY_DEFAULT_DEPTH = 10
#: The override file shipped for ``ros2 bag play --qos-profile-overrides-path`` (in share/prophec_sim/config).
PLAY_QOS_OVERRIDES_FILE = "bag_play_qos_overrides.yaml"


def play_qos_overrides() -> dict[str, dict[str, Any]]:
    """QoS overrides (rosbag2's format) for every topic whose history is deeper than the replay default:
    the latched whole-episode topics, so a node started after ``ros2 bag play`` still gets every delta."""
    from prophec_msgs_py import topics

    return {
        spec.resolved(): {
            "history": "keep_last", "depth": spec.qos.depth, "reliability": spec.qos.reliability.value,
            "durability": spec.qos.durability.value,
        }
        for spec in topics.ALL_TOPICS if spec.qos.depth > ROSBAG2_PLAY_DEFAULT_DEPTH
    }

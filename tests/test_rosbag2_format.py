"""Bags exactly as Jazzy's rosbag2 writes them (no ROS traffic; the SIGKILLed-recorder case over DDS is
in tests/test_bags.py): ``<bag>_0.mcap``, ``ros_distro: jazzy``, ``topic_type_hash`` per channel, a
``rosbag2`` metadata record at open and at close, a file a rosbag2-style reindex finds after a kill,
and the shipped ``ros2 bag play`` QoS override file."""

from __future__ import annotations

import shutil
from pathlib import Path

import pytest
import yaml

from prophec_msgs_py import messages, topics
from prophec_msgs_py.search import EpisodeState
from prophec_sim.bags import rosbag2_mcap, storage

ROOT = Path(__file__).resolve().parent.parent
OVERRIDES = ROOT / "src/prophec_sim/config" / rosbag2_mcap.PLAY_QOS_OVERRIDES_FILE
#: Messages written before the simulated kill.
MESSAGES_BEFORE_KILL = 5


def _request_items(count: int) -> list[storage.BagMessage]:
    items = []
    for i in range(count):
        status = messages.EpisodeStatus(episode_id=f"e{i}", state=EpisodeState.SEARCHING)
        items.append(storage.BagMessage(topics.EPISODE_STATUS.resolved(), topics.STRING, 1_000 + i,
                                        storage.string_cdr(messages.encode(status))))
    return items


def test_reindex_pattern_is_rosbag2s() -> None:
    pattern = rosbag2_mcap.STORAGE_FILE_PATTERN
    assert pattern.fullmatch("episode_0.mcap") and pattern.fullmatch("my_bag_12.mcap")
    assert not pattern.fullmatch("episode.mcap") and not pattern.fullmatch("metadata.yaml")


def test_closed_bag_has_rosbag2s_names_metadata_and_channel_hashes(tmp_path: Path) -> None:
    bag = storage.write_bag(tmp_path / "closed", _request_items(3), topics.ALL_TOPICS)
    assert sorted(p.name for p in bag.iterdir()) == ["closed_0.mcap", "metadata.yaml"]
    info = yaml.safe_load((bag / "metadata.yaml").read_text())["rosbag2_bagfile_information"]
    assert info["ros_distro"] == "jazzy" and info["relative_file_paths"] == ["closed_0.mcap"]
    records, channels = rosbag2_mcap.storage_facts(bag / "closed_0.mcap")
    opening, closing = (yaml.safe_load(r) for r in records)
    assert opening["ros_distro"] == closing["ros_distro"] == "jazzy"
    assert opening["message_count"] == 0 and closing["message_count"] == 3
    assert closing["relative_file_paths"] == ["closed_0.mcap"]
    hashes = {t["topic_metadata"]["name"]: t["topic_metadata"]["type_description_hash"]
              for t in info["topics_with_message_count"]}
    assert set(channels) == {t.resolved() for t in topics.ALL_TOPICS}
    for topic, metadata in channels.items():
        assert metadata["topic_type_hash"] == hashes[topic] and metadata["topic_type_hash"].startswith("RIHS01_")
        assert "offered_qos_profiles" in metadata
    contents = storage.read_bag(bag)
    assert contents.complete and len(contents.messages) == 3


def test_killed_writer_file_is_found_by_reindex_and_names_its_distro(tmp_path: Path) -> None:
    writer = storage.BagWriter(tmp_path / "live", topics.ALL_TOPICS, chunk_max_age_s=0.0)  # a chunk per message
    writer.open()
    try:
        for item in _request_items(MESSAGES_BEFORE_KILL):
            writer.write(item.topic, item.log_time_ns, item.data)
        killed = tmp_path / "killed"
        killed.mkdir()
        shutil.copyfile(tmp_path / "live" / "live_0.mcap", killed / "killed_0.mcap")  # the file as a kill leaves it
    finally:
        writer.close()
    assert rosbag2_mcap.reindex_files(killed) == [killed / "killed_0.mcap"]
    records, channels = rosbag2_mcap.storage_facts(killed / "killed_0.mcap")
    assert len(records) == 1 and yaml.safe_load(records[0])["ros_distro"] == "jazzy"  # the record written at open
    assert channels[topics.EPISODE_STATUS.resolved()]["topic_type_hash"].startswith("RIHS01_")
    contents = storage.read_bag(killed)
    assert not contents.complete and len(contents.messages) == MESSAGES_BEFORE_KILL


def test_shipped_play_qos_overrides_match_the_topics() -> None:
    shipped = yaml.safe_load(OVERRIDES.read_text(encoding="utf-8"))
    assert shipped == rosbag2_mcap.play_qos_overrides()
    deep = {t.resolved() for t in topics.ALL_TOPICS if t.qos.depth > rosbag2_mcap.ROSBAG2_PLAY_DEFAULT_DEPTH}
    assert set(shipped) == deep and topics.SCENE_GRAPH.resolved() in deep
    assert shipped[topics.SCENE_GRAPH.resolved()] == {"history": "keep_last", "depth": topics.EPISODE_HISTORY_DEPTH,
                                                      "reliability": "reliable", "durability": "transient_local"}


@pytest.mark.parametrize("text", ["ros_distro: humble", "version: 9"])
def test_unexpected_metadata_text_is_refused(text: str) -> None:
    with pytest.raises(ValueError, match="ros_distro: rosbags"):
        rosbag2_mcap.with_ros_distro(text)


def test_a_bag_in_the_layout_written_before_still_reads(tmp_path: Path) -> None:
    """Bags recorded before this format change: ``<bag>.mcap``, ``ros_distro: rosbags``, the same
    absolute topic names (``/prophec/...``, what relative names resolve to in the root namespace)."""
    bag = storage.write_bag(tmp_path / "old", _request_items(4), topics.ALL_TOPICS)
    (bag / "old_0.mcap").rename(bag / "old.mcap")
    metadata = bag / "metadata.yaml"
    metadata.write_text(metadata.read_text().replace("old_0.mcap", "old.mcap").replace(
        "ros_distro: jazzy", "ros_distro: rosbags"))
    contents = storage.read_bag(bag)
    assert contents.complete and len(contents.messages) == 4
    assert {m.topic for m in contents.messages} == {topics.EPISODE_STATUS.resolved()} == {"/prophec/episode_status"}
    assert rosbag2_mcap.reindex_files(bag) == []  # why the new name matters: reindex never saw these files

"""Memory: per-type payload limits that fit the largest real messages, reader depths that bound what a
flood can make a node hold, and a flood of the largest valid messages into live nodes, after which
every node is back under ``SETTLED_RSS_LIMIT_MIB``.

Why: with one 8 MB limit for every type and deep readers, fifty valid 8 MB snapshots would pin
about 400 MiB in each of the planner and the executor and delay the next episode by tens of
seconds; with readers that keep every buffer they grew (the rmw's default memory policy) and
glibc's dynamic mmap threshold, fifty 4 MiB snapshots leave the planner at about 235 MiB and the
executor at about 210 MiB for good.
"""

from __future__ import annotations


import pytest

from prophec_msgs_py import messages, topics
from prophec_msgs_py.messages import limits
from prophec_msgs_py.search import EpisodeState, Method

#: Resident memory a node may reach while samples wait in its readers (MiB).
RSS_LIMIT_MIB = 300.0
#: Share of that limit the nodes' JSON readers may hold at their depth x payload limit while samples
#: wait (the rest: the process itself, about 80-105 MiB measured, and transient decoding).
READER_SHARE = 0.5
#: Resident memory every node is back under once it has digested the flood and run an episode (MiB):
#: readers free a taken sample's buffer (``prophec_msgs_py.ros.process_memory``).
SETTLED_RSS_LIMIT_MIB = 150.0
#: What each node subscribes to (the node docs in docs/nodes.md).
SUBSCRIBED = {
    topics.PLANNER_NODE: (topics.SEARCH_REQUEST, topics.SCENE_GRAPH, topics.OBSERVATION),
    topics.EXECUTOR_NODE: (topics.SEARCH_REQUEST, topics.SCENE_GRAPH, topics.OBSERVATION, topics.LEAF_GOAL),
    topics.SIM_NODE: (topics.SEARCH_REQUEST, topics.ARRIVAL, topics.SNAPSHOT_REQUEST, topics.LEAF_GOAL),
}
#: Synthetic 200-room building the scene-graph limit must hold with headroom (10 furniture per room,
#: above the data set's densest rooms).
LARGE_ROOMS, LARGE_FURNITURE = 200, 2_000
#: Headroom the scene-graph limit keeps over that building's snapshot.
SNAPSHOT_HEADROOM = 2.0
#: Messages per flooded topic.
FLOOD_COUNT = 50


def _payload_type(topic: topics.TopicSpec) -> str:
    return next(cls.NAME for cls in (messages.SceneGraphUpdate, messages.SearchRequest, messages.LeafGoal,
                                     messages.Arrival, messages.Observation, messages.SnapshotRequest)
                if cls.__name__ == topic.payload)


def test_every_message_type_has_its_own_limit_and_the_largest_is_the_global_one() -> None:
    names = {cls.NAME for cls in messages.MESSAGE_TYPES.values()}  # every registered message type
    assert names == set(limits.MAX_PAYLOAD_BYTES_BY_MESSAGE)
    assert limits.MAX_PAYLOAD_BYTES == max(limits.MAX_PAYLOAD_BYTES_BY_MESSAGE.values())
    assert limits.max_payload_bytes("snapshot_request") < limits.max_payload_bytes("scene_graph_update")


def test_the_scene_graph_limit_fits_a_200_room_building_with_headroom() -> None:
    from prophec_msgs_py.household_tables import default_link_model

    from prophec_sim.episode.planner_benchmark import synthetic_building

    house = synthetic_building(LARGE_ROOMS, LARGE_FURNITURE, default_link_model())
    text = messages.encode(messages.snapshot_of(house.graph, 0, house.id, "an-episode-id"))
    size = len(text.encode())
    print(f"\nsynthetic {LARGE_ROOMS} rooms / {LARGE_FURNITURE} furniture: {len(house.graph)} nodes, "
          f"snapshot {size / 1e6:.2f} MB; limit {limits.MAX_SCENE_GRAPH_UPDATE_BYTES / 1e6:.2f} MB")
    assert SNAPSHOT_HEADROOM * size <= limits.max_payload_bytes("scene_graph_update")
    assert messages.decode(text, messages.SceneGraphUpdate).to_graph() == house.graph
    leaves = house.graph.candidate_leaves()
    goal = messages.LeafGoal(episode_id="an-episode-id", decision_index=0, node_id=leaves[0], position=(0.0, 0.0),
                             method=Method.PROPHEC_DOMAIN,
                             belief={leaf: 1.0 / len(leaves) for leaf in leaves})
    assert SNAPSHOT_HEADROOM * len(messages.encode(goal).encode()) <= limits.max_payload_bytes("leaf_goal")


def test_small_messages_at_every_field_limit_fit_their_limit() -> None:
    """Every string at its maximum length, in characters JSON escapes (6 bytes each): still valid."""
    worst = "\x01"
    text = worst * limits.MAX_STRING_LENGTH
    ident = worst * limits.MAX_ID_LENGTH
    cases = [
        messages.SnapshotRequest(requester=ident, reason=text),
        messages.Arrival(episode_id=ident, decision_index=0, node_id=ident, reached=False, reason=text),
        messages.EpisodeStatus(episode_id=ident, state=EpisodeState.FAILED, reason=text),
        messages.ErrorReport(node=ident, topic=ident, reason=text, excerpt=worst * limits.MAX_EXCERPT_CHARS),
    ]
    for message in cases:
        size = len(messages.encode(message).encode())
        assert size <= limits.max_payload_bytes(message.NAME), (message.NAME, size)


def test_a_payload_over_its_type_limit_is_rejected_before_parsing(monkeypatch: pytest.MonkeyPatch) -> None:
    from prophec_msgs_py.messages import codec

    head = '{"schema":"prophec/snapshot_request/1","requester":"x","reason":"'
    big = head + "a" * limits.max_payload_bytes("snapshot_request") + '"}'
    assert len(big) < limits.MAX_PAYLOAD_BYTES  # only the type's own limit catches it
    with pytest.raises(messages.MessageError, match=r"MAX_PAYLOAD_BYTES_BY_MESSAGE\['snapshot_request'\]"):
        messages.decode(big)  # type learnt from the schema, checked after parsing
    calls: list[str] = []
    monkeypatch.setattr(codec.json, "loads", lambda *a, **k: calls.append("parsed"))
    with pytest.raises(messages.MessageError, match=r"MAX_PAYLOAD_BYTES_BY_MESSAGE\['snapshot_request'\]"):
        messages.decode(big, messages.SnapshotRequest)  # the type is known: rejected unparsed
    assert calls == []


@pytest.mark.parametrize("node", sorted(SUBSCRIBED))
def test_what_a_nodes_readers_can_pin_is_bounded(node: str) -> None:
    """Depth x payload limit over a node's JSON subscriptions: what a flood of valid messages can make
    its DDS readers hold; it must leave the process room under the RSS limit."""
    pinned = sum(t.reader_qos.depth * limits.max_payload_bytes(_payload_type(t)) for t in SUBSCRIBED[node])
    print(f"\n{node}: readers can pin {pinned / 2**20:.1f} MiB")
    assert pinned <= READER_SHARE * RSS_LIMIT_MIB * 2**20


#: Monitor node name of this module's ``session`` (tests/conftest.py).
SESSION_MONITOR = "prophec_flood_test"


@pytest.mark.ros
def test_a_flood_of_the_largest_valid_messages_leaves_every_node_small_and_correct(session) -> None:
    from prophec_sim.hardening.flood import SUBSCRIBERS, flood
    from prophec_sim.hardening.long_run import EPISODE_TIMEOUT_S, mib

    # The episode after the flood starts once every node reported the sentinel sent after the flood
    # on each topic it subscribes to (an event: the node took every sample queued before it), so a
    # busy machine makes the digest slower, never the episode fail. Its speed (first goal 0.1-2 s
    # here) is a figure the flood script prints, not a timed assertion.
    report = flood(session, FLOOD_COUNT, episode_timeout_s=EPISODE_TIMEOUT_S)
    print("\n" + "\n".join(report.lines()))
    assert set(report.after) == set(SUBSCRIBED), session.logs()  # every node still runs
    assert report.digested, (report.lines(), session.logs()[-3000:])
    assert {(n, t) for t, nodes in SUBSCRIBERS.items() for n in nodes} == {
        (node, topic.name) for node, subscribed in SUBSCRIBED.items() for topic in subscribed
        if topic.name in SUBSCRIBERS}  # the sentinels reach every subscriber of a flooded topic
    for name, sample in report.after.items():
        assert mib(sample.rss_bytes) < SETTLED_RSS_LIMIT_MIB, (name, report.lines())
    assert report.episode_before.correct, report.lines()
    assert report.episode_after.correct, (report.lines(), session.logs()[-3000:])  # same decisions as the runner

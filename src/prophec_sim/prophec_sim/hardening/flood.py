"""Memory flood: the largest *valid* message of every JSON type a node subscribes to, many times at
full rate, then a normal episode.

Why: DDS readers keep up to their history depth of samples, and Fast DDS payload pools keep the
buffers they grew for the largest sample seen, so the size a message type may have, times the depth
a reader keeps, is memory a node may hold for good. The contract's per-type payload limits
(``prophec_msgs_py.messages.limits``) and the readers' depths (``prophec_msgs_py.topics``) bound it;
this script measures what a node holds after the worst valid traffic, and whether the next episode
still matches the runner and runs at its usual speed.

Flooded (each message for an episode that is not running, so it is buffered or reported, never
acted on): scene-graph snapshots, observations, leaf goals, arrivals, snapshot requests. Not
flooded: search requests (each one starts an episode: a request flood is a request flood, not a
memory test; depth 1) and the map (a valid map replaces the executor's floor plan).

Digested: after the flood one malformed *sentinel* goes out on every flooded topic; each node that
subscribes to the topic reports it on /prophec/errors once it has taken every sample queued before it
(a reader delivers in order). All sentinel reports in = the nodes finished digesting the flood: the
episode after starts then, and its first-goal latency is the node's usual speed, not its backlog.

At once: with ``at_once`` (``--at-once``) the episode after the flood is requested as soon as the
flood is sent, before any sentinel: its first-goal latency then includes whatever the nodes still had
to digest (the figure a user sees), and the sentinels are awaited after the episode.

Run: ``python -m prophec_sim.hardening.flood --count 50 [--at-once]`` (prints RSS per node before and
after, the time the nodes took to digest the flood and the next episode's first-goal latency).
"""

from __future__ import annotations

import argparse
import logging
import sys
import tempfile
import time
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass, replace
from pathlib import Path

from prophec_msgs_py import messages, topics
from prophec_msgs_py.messages import limits
from prophec_msgs_py.scene_graph import Edge, Node, NodeClass, Relation
from prophec_msgs_py.search import Method, PlannerConfig, Scenario

from prophec_sim.hardening.long_run import EPISODE_TIMEOUT_S, EpisodeOutcome, ProcessSample, SuiteSession, mib


#: Messages per flooded topic (more than the 16 samples a node's scene-graph reader keeps).
DEFAULT_COUNT = 50
#: Resident memory a node may hold after the flood and the episode after it (MiB): about 85-110 MiB
#: before the flood, plus what a flood may leave (``prophec_msgs_py.ros.process_memory``).
RSS_LIMIT_MIB = 150.0
#: Episode id of every flooded message: not the running episode, so nothing acts on it.
FLOOD_EPISODE = "flood-not-running"
#: Bytes a filled message stays under its limit (JSON framing varies by a few bytes per field).
FILL_MARGIN_BYTES = 64
#: Characters of the long ids and labels the flood messages are built from (the contract's maximum).
LONG_TEXT = "x" * limits.MAX_ID_LENGTH
#: Hang guard of the wait for every sentinel report (s): digesting takes 5-40 s here, by load.
DIGEST_TIMEOUT_S = 600.0
#: Text of the malformed sentinel sent on each flooded topic after the flood (not JSON).
SENTINEL_PREFIX = "flood sentinel (not a JSON payload) on "
#: The episode run before and after the flood (a found target on the hardening house).
EPISODE_TARGET = "book"


def _long(prefix: str, i: int) -> str:
    """A distinct id or label of the contract's maximum length."""
    head = f"{prefix}{i}-"
    return head + LONG_TEXT[: limits.MAX_ID_LENGTH - len(head)]


def _snapshot(n: int) -> messages.SceneGraphUpdate:
    rooms = [Node(_long("r", i), NodeClass.ROOM, _long("l", i), (float(i), 0.0)) for i in range(n)]
    building = Node("building", NodeClass.BUILDING, "house", (0.0, 0.0))
    edges = tuple(Edge("building", room.id, Relation.CONTAINS) for room in rooms)
    return messages.SceneGraphUpdate(kind=messages.UpdateKind.SNAPSHOT, seq=0, house_id=_long("h", 0),
                                     episode_id=FLOOD_EPISODE, nodes=(building, *rooms), edges=edges)


def _observation(n: int) -> messages.Observation:
    return messages.Observation(episode_id=FLOOD_EPISODE, decision_index=0, node_reached=_long("n", 0), found=False,
                                revealed_node_ids=tuple(_long("o", i) for i in range(n)), reason=LONG_TEXT)


def _leaf_goal(n: int) -> messages.LeafGoal:
    leaves = [_long("g", i) for i in range(max(n, 1))]
    return messages.LeafGoal(episode_id=FLOOD_EPISODE, decision_index=0, node_id=leaves[0], position=(0.0, 0.0),
                             method=Method.PROPHEC_DOMAIN, belief={leaf: 1.0 / len(leaves) for leaf in leaves})


def _arrival(n: int) -> messages.Arrival:
    return messages.Arrival(episode_id=FLOOD_EPISODE, decision_index=0, node_id=_long("a", 0), reached=False,
                            reason="y" * min(n, limits.MAX_STRING_LENGTH))


def _snapshot_request(n: int) -> messages.SnapshotRequest:
    return messages.SnapshotRequest(requester=_long("q", 0), reason="y" * min(n, limits.MAX_STRING_LENGTH))


#: Builders of a message of each flooded type from a size knob ``n`` (items or characters).
BUILDERS: dict[str, Callable[[int], messages.Message]] = {
    topics.SCENE_GRAPH.name: _snapshot,
    topics.OBSERVATION.name: _observation,
    topics.LEAF_GOAL.name: _leaf_goal,
    topics.ARRIVAL.name: _arrival,
    topics.SNAPSHOT_REQUEST.name: _snapshot_request,
}
#: How ``wait_digested`` names the monitor itself among the nodes.
MONITOR = "monitor"
#: The nodes subscribing to each flooded topic: who reports its sentinel (docs/nodes.md).
SUBSCRIBERS: dict[str, tuple[str, ...]] = {
    topics.SCENE_GRAPH.name: (topics.PLANNER_NODE, topics.EXECUTOR_NODE),
    topics.OBSERVATION.name: (topics.PLANNER_NODE, topics.EXECUTOR_NODE),
    topics.LEAF_GOAL.name: (topics.EXECUTOR_NODE, topics.SIM_NODE),
    topics.ARRIVAL.name: (topics.SIM_NODE,),
    topics.SNAPSHOT_REQUEST.name: (topics.SIM_NODE,),
}
#: Largest size knob tried (beyond it the count limits, not the byte limit, bind).
MAX_KNOB = limits.MAX_ITEMS


def largest_valid(topic: str) -> str:
    """The largest payload of ``topic``'s type its builder makes that still encodes (validated, within
    the type's byte limit): a binary search over the size knob."""
    build = BUILDERS[topic]

    def fits(n: int) -> str | None:
        try:
            return messages.encode(build(n))
        except messages.MessageError:
            return None

    low, high = 1, MAX_KNOB
    best = fits(low)
    if best is None:
        raise ValueError(f"{topic}: even the smallest flood message is invalid")
    while low < high:
        mid = (low + high + 1) // 2
        text = fits(mid)
        if text is not None:
            low, best = mid, text
        else:
            high = mid - 1
    return best


@dataclass(frozen=True)
class FloodReport:
    """Memory per node before and after the flood, and the episodes around it."""

    sizes: Mapping[str, int]  # bytes of the flood message per topic
    count: int
    flood_s: float
    before: Mapping[str, ProcessSample]
    after: Mapping[str, ProcessSample]
    episode_before: EpisodeOutcome
    episode_after: EpisodeOutcome
    #: Seconds from the end of the flood until every sentinel was reported (None: not within the guard).
    digest_s: float | None = None
    #: (node, topic) pairs whose sentinel report never came.
    undigested: tuple[tuple[str, str], ...] = ()
    #: Whether the episode after was requested right after the flood (before the sentinels).
    at_once: bool = False

    @property
    def digested(self) -> bool:
        return self.digest_s is not None

    def lines(self) -> list[str]:
        out = [f"flooded {self.count} x each of: "
               + ", ".join(f"{name} {size / 1024:.1f} KiB" for name, size in self.sizes.items())
               + f" in {self.flood_s:.1f} s"]
        since = "the episode after it" if self.at_once else "it"
        out.append(f"nodes digested the flood {self.digest_s:.1f} s after {since} (every sentinel reported)"
                   if self.digest_s is not None else
                   f"nodes did NOT digest the flood within {DIGEST_TIMEOUT_S:g} s: no sentinel report from "
                   + ", ".join(f"{node} on {topic}" for node, topic in self.undigested))
        for name in self.after:
            before, after = self.before.get(name), self.after[name]
            flag = "OK" if mib(after.rss_bytes) < RSS_LIMIT_MIB else "OVER LIMIT"
            out.append(f"{name}: RSS {mib(before.rss_bytes) if before else float('nan'):.1f} MiB -> "
                       f"{mib(after.rss_bytes):.1f} MiB after the flood (limit {RSS_LIMIT_MIB:.0f} MiB: {flag}), "
                       f"peak {mib(after.hwm_bytes):.1f} MiB")
        for when, outcome in (("before", self.episode_before), ("after", self.episode_after)):
            first = f"{outcome.first_goal_s:.2f} s" if outcome.first_goal_s is not None else "none"
            if when == "after":
                when += (" (requested right after it; compared on its status)" if self.at_once
                         else " (requested once it was digested)")
            out.append(f"episode {when} the flood: {outcome.state.value if outcome.state else 'TIMEOUT'}, "
                       f"{outcome.decisions} decisions, first goal after {first}, {outcome.elapsed_s:.2f} s, "
                       f"{'identical to the runner' if outcome.correct else 'MISMATCH ' + '; '.join(outcome.mismatches)}")
        return out


def _request(episode_id: str) -> messages.SearchRequest:
    return messages.SearchRequest(episode_id=episode_id, target=EPISODE_TARGET, method=Method.PROPHEC_DOMAIN,
                                  scenario=Scenario.PARTIALLY_OBSERVED, planner=PlannerConfig(seed=1))


def flood(session: SuiteSession, count: int = DEFAULT_COUNT, flooded: Sequence[str] = tuple(BUILDERS),
          episode_timeout_s: float = EPISODE_TIMEOUT_S, at_once: bool = False) -> FloodReport:
    """Episode, flood of ``count`` largest valid messages per topic, episode, memory sample.

    ``episode_timeout_s`` bounds the episode after the flood (it times out as not correct); ``at_once``
    requests it before waiting for the sentinels (see the module doc)."""
    episode_before = session.run_episode(_request("flood-before"))
    session.forget()
    before = session.samples()
    payloads = {topic: largest_valid(topic) for topic in flooded}
    specs = {topic: topics.topic_by_suffix(topic[len(topics.NAMESPACE) + 1:]) for topic in flooded}
    started = time.monotonic()
    for _ in range(count):
        for topic, text in payloads.items():
            session.monitor.publish_text(specs[topic], text)
    flood_s = time.monotonic() - started
    if at_once:
        episode_after = _judged_on_status(session.run_episode(_request("flood-after"), episode_timeout_s))
        digest_s, undigested = wait_digested(session, specs)
    else:
        digest_s, undigested = wait_digested(session, specs)
        session.forget()
        episode_after = session.run_episode(_request("flood-after"), episode_timeout_s)
    after = session.samples()
    session.forget()
    return FloodReport({t: len(p.encode()) for t, p in payloads.items()}, count, flood_s, before, after,
                       episode_before, episode_after, digest_s, undigested, at_once)


#: Starts of the runner-comparison mismatches that come from the planner's status alone
#: (``long_run.compare_with_runner``).
STATUS_MISMATCHES = ("no terminal status", "outcome ")


def _judged_on_status(outcome: EpisodeOutcome) -> EpisodeOutcome:
    """``outcome`` compared with the runner on the planner's terminal status only (state, decision
    count): requested right after the flood, the episode's goals and observations reach this monitor
    while it still digests the flood itself (its goal reader keeps one sample), so they are not
    compared."""
    kept = tuple(m for m in outcome.mismatches
                 if m.startswith(STATUS_MISMATCHES) or m.split(" ", 2)[1:2] == ["decisions,"])
    return replace(outcome, mismatches=kept)


def sentinel(topic: str) -> str:
    """The malformed payload sent on ``topic`` after the flood (its report names the topic)."""
    return SENTINEL_PREFIX + topic


def wait_digested(session: SuiteSession, specs: Mapping[str, topics.TopicSpec],
                  timeout_s: float = DIGEST_TIMEOUT_S) -> tuple[float | None, tuple[tuple[str, str], ...]]:
    """Send a sentinel on every flooded topic and wait until each subscribing node reported it:
    (seconds it took, or None; the (node, topic) pairs still missing)."""
    monitor = session.monitor
    started = time.monotonic()
    for topic, spec in specs.items():
        monitor.publish_text(spec, sentinel(topic))
    expected = {(node, topic) for topic in specs for node in SUBSCRIBERS.get(topic, ())}
    expected |= {(MONITOR, topic) for topic in specs if topic in monitor.received}

    def missing() -> set[tuple[str, str]]:
        seen = {(r.node, r.topic) for r in monitor.of(topics.ERRORS, messages.ErrorReport)
                if r.excerpt.startswith(SENTINEL_PREFIX)}
        # The monitor hears its own flood too: digested once its own sentinel came back (the only
        # malformed sample it collected since the flood began).
        seen |= {(MONITOR, topic) for topic in specs
                 if any(isinstance(item, messages.MessageError) for item in monitor.received.get(topic, ()))}
        return expected - seen

    done = monitor.spin_until(lambda: not missing(), timeout_s)
    return (time.monotonic() - started if done else None), tuple(sorted(missing()))


def main(argv: Sequence[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--count", type=int, default=DEFAULT_COUNT, help="messages per flooded topic")
    parser.add_argument("--out", type=Path, default=None, help="folder for node logs (default: a temp folder)")
    parser.add_argument("--at-once", action="store_true",
                        help="request the episode after the flood at once, before the nodes digested it")
    args = parser.parse_args(argv)
    logging.basicConfig(level=logging.WARNING)

    from prophec_sim.nodes.ros_env import claim_domain, private_ros_environment

    out = args.out or Path(tempfile.mkdtemp(prefix="prophec-flood-"))
    domain, _lock = claim_domain()
    private_ros_environment(domain, out / "ros_log")
    session = SuiteSession(out / "node_logs", monitor_name="prophec_flood")
    try:
        session.start()
        if not session.wait_ready():
            print("nodes did not come up\n" + session.logs())
            return 1
        report = flood(session, args.count, at_once=args.at_once)
        for line in report.lines():
            print(line)
        ok = (all(mib(s.rss_bytes) < RSS_LIMIT_MIB for s in report.after.values()) and report.episode_after.correct
              and report.digested)
        return 0 if ok else 1
    finally:
        session.close()


if __name__ == "__main__":
    sys.exit(main())

"""Fuzzed input on every topic the nodes subscribe to, at full rate, over DDS.

Why: the nodes' inputs cross process boundaries (and, with a real robot, machines); a malformed or
hostile message must be rejected, counted and reported, never crash a node, never change the
result of the next episode. For each subscribed topic this publishes ``--per-topic`` generated
messages as fast as the publisher goes: random bytes as strings, truncated and mutated valid JSON,
valid JSON with wrong types, out-of-range numbers, unknown ids, unknown fields and schemas, huge
arrays, deep nesting, oversized payloads, raw CDR that is malformed or carries invalid UTF-8; and
for the nav_msgs/OccupancyGrid map topic malformed grids (wrong data length, zero/huge dims,
zero/negative/non-finite resolution, non-finite origin, malformed CDR). On ``map_info`` (executor
and planner) and ``goal_ack`` (planner) the unknown ids are valid messages of foreign sim instances
and unknown episodes; after the map_info burst ``FOREIGN_ANNOUNCEMENTS`` valid foreign MapInfos go
out one by one (none dropped), more than the executor's map book holds, and the next episode shows
the real sim's map survived them.

Rejections are counted twice: from each node's log ("rejected message on <topic>") and from a live
subscription to /prophec/errors in a separate thread (the topic is latched with depth 100 only, so a
late reader would miss most). Each node's parameter service is probed right after a burst (while it
drains its queue) and after it. A normal episode runs before the fuzzing (clean start) and after it;
both must equal the episode runner's.

Run: ``python -m prophec_sim.hardening.fuzz --per-topic 10000 [--topics map_info goal_ack]`` (prints the figures).
"""

from __future__ import annotations

import logging
import math
import re
import sys
import tempfile
import threading
import time
from collections import Counter
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from prophec_msgs_py.cli_errors import CliParser, bad_input_guard, positive_int
from prophec_msgs_py.messages.types import DIGEST_HEX_CHARS
from prophec_msgs_py.search import Method, PlannerConfig, Scenario
from prophec_msgs_py.sim_identity import MAX_KNOWN_MAPS, grid_digest
from prophec_msgs_py.topics import TopicSpec

from prophec_msgs_py import messages, topics
from prophec_sim.hardening.fuzz_inputs import (
    DROPPED_BY_RMW,
    FUZZED_TOPICS,
    FuzzContext,
    FuzzItem,
    _size,
    iterate,
)

log = logging.getLogger(__name__)


#: Which node subscribes to which topic (every subscription of the three nodes).
SUBSCRIBERS: Mapping[str, tuple[str, ...]] = {
    topics.SEARCH_REQUEST.name: (topics.SIM_NODE, topics.EXECUTOR_NODE, topics.PLANNER_NODE),
    topics.ARRIVAL.name: (topics.SIM_NODE, topics.PLANNER_NODE),  # the planner: arrivals explain observations
    topics.SNAPSHOT_REQUEST.name: (topics.SIM_NODE,),
    topics.MAP.name: (topics.EXECUTOR_NODE, topics.PLANNER_NODE),  # both match grids to MapInfos (MapBook)
    topics.MAP_INFO.name: (topics.EXECUTOR_NODE, topics.PLANNER_NODE),  # both through GraphTracker's SimPresence
    topics.GOAL_ACK.name: (topics.PLANNER_NODE,),
    topics.SCENE_GRAPH.name: (topics.EXECUTOR_NODE, topics.PLANNER_NODE),
    topics.OBSERVATION.name: (topics.EXECUTOR_NODE, topics.PLANNER_NODE),
    topics.LEAF_GOAL.name: (topics.EXECUTOR_NODE, topics.SIM_NODE),  # the sim: goals say which arrivals it checks
}


#: Subscription depth of the live error counter: deeper than any burst of reports it must absorb.
COUNTER_DEPTH = 20_000


#: A burst counts as drained once no node logged a new rejection for this long (s).
QUIET_S = 2.0


#: Longest wait for a node to drain its queue after a burst (s).
DRAIN_TIMEOUT_S = 300.0


#: Bound for a parameter-service answer (s): "the node stays responsive".
SERVICE_TIMEOUT_S = 30.0


#: Executor goal_wait_s during fuzzing: well-formed goals it cannot judge are dropped (and reported) this fast.
FUZZ_GOAL_WAIT_S = 2.0


REJECTION_RE = re.compile(rb"rejected message on (/?[^\s:]+):")  # names are relative (prophec/...)


CRASH_RE = re.compile(rb"Traceback \(most recent call last\)")


class ErrorCounter:
    """Counts ErrorReports on /prophec/errors by (node, topic), from a private context in a thread."""

    def __init__(self) -> None:
        import rclpy
        from prophec_msgs_py.ros.adapter import make_subscription
        from rclpy.context import Context
        from rclpy.executors import SingleThreadedExecutor

        self.context = Context()
        rclpy.init(context=self.context)
        self.node = rclpy.create_node("prophec_fuzz_error_counter", context=self.context)
        self.executor = SingleThreadedExecutor(context=self.context)
        self.executor.add_node(self.node)
        self.counts: Counter[tuple[str, str]] = Counter()
        self.undecodable = 0
        self._lock = threading.Lock()
        self._stop = threading.Event()
        make_subscription(self.node, topics.ERRORS, self._on_error, min_depth=COUNTER_DEPTH)
        self._thread = threading.Thread(target=self._spin, name="error-counter", daemon=True)
        self._thread.start()

    def _on_error(self, msg: Any) -> None:
        try:
            report = messages.decode(msg.data, messages.ErrorReport)
        except messages.MessageError:
            with self._lock:
                self.undecodable += 1
            return
        with self._lock:
            self.counts[(report.node, report.topic)] += 1

    def _spin(self) -> None:
        while not self._stop.is_set():
            self.executor.spin_once(timeout_sec=0.05)

    def snapshot(self) -> Counter[tuple[str, str]]:
        with self._lock:
            return Counter(self.counts)

    def close(self) -> None:
        import rclpy

        self._stop.set()
        self._thread.join(timeout=5.0)
        self.executor.shutdown()
        self.node.destroy_node()
        rclpy.try_shutdown(context=self.context)


class LogTail:
    """Counts the rejections a node logged (``rejected message on <topic>``) by reading its log file."""

    def __init__(self, path: Path) -> None:
        self.path = path
        self.offset = 0
        self.counts: Counter[str] = Counter()
        self.crashes = 0
        self._rest = b""

    def update(self) -> Counter[str]:
        try:
            with open(self.path, "rb") as handle:
                handle.seek(self.offset)
                chunk = handle.read()
        except OSError:
            return Counter(self.counts)
        self.offset += len(chunk)
        data = self._rest + chunk
        cut = data.rfind(b"\n") + 1
        complete, self._rest = data[:cut], data[cut:]
        for match in REJECTION_RE.finditer(complete):
            self.counts[match.group(1).decode("ascii", errors="replace")] += 1
        self.crashes += len(CRASH_RE.findall(complete))
        return Counter(self.counts)


def parameter_latency_s(monitor: Any, node_name: str, timeout_s: float = SERVICE_TIMEOUT_S) -> float | None:
    """Seconds until ``/<node>/get_parameters`` answers (None: no answer within ``timeout_s``)."""
    from rcl_interfaces.srv import GetParameters

    client = monitor.node.create_client(GetParameters, f"/{node_name}/get_parameters")
    try:
        started = time.monotonic()
        if not client.wait_for_service(timeout_sec=timeout_s):
            return None
        request = GetParameters.Request()
        request.names = ["use_sim_time"]
        future = client.call_async(request)
        end = started + timeout_s
        while not future.done() and time.monotonic() < end:
            monitor.executor.spin_once(timeout_sec=0.02)
        return time.monotonic() - started if future.done() else None
    finally:
        monitor.node.destroy_client(client)


@dataclass
class TopicFigures:
    topic: str
    sent: int = 0
    dropped_by_rmw: int = 0  # malformed CDR sent (Fast DDS drops it: no rejection expected)
    kinds: Counter[str] = field(default_factory=Counter)
    bytes_sent: int = 0
    generate_s: float = 0.0
    publish_s: float = 0.0
    drain_s: float = 0.0
    logged: dict[str, int] = field(default_factory=dict)  # node -> rejections on this topic (log)
    live: dict[str, int] = field(default_factory=dict)  # node -> ErrorReports on this topic (live subscription)
    other_reports: dict[str, int] = field(default_factory=dict)  # "node@topic" -> reports on other topics
    foreign_announcements: int = 0  # valid MapInfos of foreign instances sent one by one (map_info only)
    latency_busy_s: dict[str, float | None] = field(default_factory=dict)
    latency_idle_s: dict[str, float | None] = field(default_factory=dict)
    running: dict[str, bool] = field(default_factory=dict)

    @property
    def rate_per_s(self) -> float:
        return self.sent / self.publish_s if self.publish_s > 0 else math.inf

    def line(self) -> str:
        nodes = ", ".join(
            f"{n}: {self.logged.get(n, 0)} logged / {self.live.get(n, 0)} live, "
            f"param service {_ms(self.latency_busy_s.get(n))} busy / {_ms(self.latency_idle_s.get(n))} idle"
            for n in SUBSCRIBERS[self.topic]
        )
        extra = f"; reports on other topics {self.other_reports}" if self.other_reports else ""
        if self.foreign_announcements:
            extra += f"; then {self.foreign_announcements} valid MapInfos of foreign sim instances, one by one"
        return (f"{self.topic}: sent {self.sent} ({self.dropped_by_rmw} malformed CDR), "
                f"{self.bytes_sent / 1e6:.1f} MB in {self.publish_s + self.generate_s:.2f} s = {self.rate_per_s:,.0f} msg/s "
                f"(publish calls {self.publish_s:.2f} s); "
                f"drained in {self.drain_s:.1f} s; {nodes}{extra}")


def _ms(value: float | None) -> str:
    return "NO ANSWER" if value is None else f"{1000 * value:.0f} ms"


@dataclass
class FuzzReport:
    per_topic: list[TopicFigures]
    before: Any  # EpisodeOutcome of the clean-start episode
    after: Any  # EpisodeOutcome of the episode after fuzzing
    same_goals: bool
    peak_rss_bytes: dict[str, int]
    rss_before_bytes: dict[str, int]  # after the clean-start episode, before fuzzing
    rss_after_bytes: dict[str, int]  # after the episode that follows the fuzzing (retained memory)
    crashes: dict[str, int]
    running: dict[str, bool]
    undecodable_reports: int

    def lines(self) -> list[str]:
        from prophec_sim.hardening.long_run import mib

        out = [t.line() for t in self.per_topic]
        total = sum(t.sent for t in self.per_topic)
        logged = sum(sum(t.logged.values()) for t in self.per_topic)
        live = sum(sum(t.live.values()) for t in self.per_topic)
        out.append(f"total: {total} messages sent, {logged} rejections logged by the nodes, "
                   f"{live} ErrorReports received live ({self.undecodable_reports} undecodable)")
        for name, outcome in (("before fuzzing (clean start)", self.before), ("after fuzzing", self.after)):
            verdict = "identical to the runner" if outcome.correct else f"MISMATCH: {'; '.join(outcome.mismatches)}"
            out.append(f"episode {name}: {outcome.state.value if outcome.state else 'TIMEOUT'}, "
                       f"{outcome.decisions} decisions, {outcome.elapsed_s:.2f} s, {verdict}")
        out.append(f"goals after fuzzing equal the clean start's: {self.same_goals}")
        out.append("peak RSS (VmHWM): " + ", ".join(f"{n} {mib(b):.1f} MiB" for n, b in self.peak_rss_bytes.items()))
        out.append("RSS before -> after fuzzing: " + ", ".join(
            f"{n} {mib(self.rss_before_bytes.get(n, 0)):.1f} -> {mib(b):.1f} MiB" for n, b in self.rss_after_bytes.items()))
        out.append(f"tracebacks in node logs: {self.crashes}; nodes running: {self.running}")
        return out


def _publisher(monitor: Any, topic: TopicSpec) -> Any:
    from prophec_msgs_py.ros.adapter import make_publisher

    return make_publisher(monitor.node, topic)


def _grid_msg(fields_: Mapping[str, Any]) -> Any:
    import array

    from nav_msgs.msg import OccupancyGrid as GridMsg

    msg = GridMsg()
    msg.header.frame_id = topics.MAP_FRAME_ID
    msg.info.width = int(fields_["width"])
    msg.info.height = int(fields_["height"])
    msg.info.resolution = float(fields_["resolution"])
    msg.info.origin.position.x = float(fields_["origin"][0])
    msg.info.origin.position.y = float(fields_["origin"][1])
    msg.info.origin.orientation.w = 1.0
    msg.data = array.array("b", fields_["data"])
    return msg


def _ros_message(topic: TopicSpec, item: FuzzItem) -> Any:
    """The object to publish: raw bytes, a String, or a GridMsg."""
    if item.raw is not None:
        return item.raw
    if item.grid is not None:
        return _grid_msg(item.grid)
    from std_msgs.msg import String

    msg = String()
    msg.data = item.text or ""
    return msg


def fuzz_topic(session: Any, counter: ErrorCounter, tails: Mapping[str, LogTail], topic: TopicSpec,
               count: int, seed: int, context: FuzzContext) -> TopicFigures:
    """Flood ``topic`` with ``count`` generated messages, wait for the nodes to drain, count and probe."""
    figures = TopicFigures(topic.name)
    live_before = counter.snapshot()
    logged_before = {name: tail.update() for name, tail in tails.items()}
    monitor = session.monitor
    publisher = _publisher(monitor, topic)
    subscribers = len(SUBSCRIBERS[topic.name])
    monitor.spin_until(lambda: publisher.get_subscription_count() >= subscribers, 30.0)
    started = time.monotonic()
    for item in iterate(topic.name, count, seed, context):
        msg = _ros_message(topic, item)  # generated on the fly: maps would not fit in memory all at once
        figures.kinds[item.kind] += 1
        figures.dropped_by_rmw += item.kind in DROPPED_BY_RMW
        figures.bytes_sent += _size(item)
        sent_at = time.monotonic()
        publisher.publish(msg)
        figures.publish_s += time.monotonic() - sent_at
        figures.sent += 1
    figures.generate_s = time.monotonic() - started - figures.publish_s
    if topic.name == topics.MAP_INFO.name:
        monitor.spin_for(QUIET_S)  # the burst's survivors first: the paced announcements must not be dropped
        figures.foreign_announcements = announce_foreign_maps(monitor, publisher, FOREIGN_ANNOUNCEMENTS, context,
                                                              session.house.grid)
    for name in SUBSCRIBERS[topic.name]:
        figures.latency_busy_s[name] = parameter_latency_s(monitor, name)
    # Drain: until no node logs a new rejection for QUIET_S (goals that wait are dropped after goal_wait_s).
    quiet_needed = QUIET_S + (FUZZ_GOAL_WAIT_S if topic.name == topics.LEAF_GOAL.name else 0.0)
    last = {name: tail.update() for name, tail in tails.items()}
    last_change = time.monotonic()
    while time.monotonic() - last_change < quiet_needed and time.monotonic() - started < DRAIN_TIMEOUT_S:
        monitor.spin_for(0.25)
        now = {name: tail.update() for name, tail in tails.items()}
        if now != last:
            last, last_change = now, time.monotonic()
    figures.drain_s = last_change - started
    monitor.spin_for(0.5)  # the last ErrorReports are in flight
    live_after = counter.snapshot()
    for name, tail in tails.items():
        counts = tail.update()
        figures.logged[name] = counts[topic.name] - logged_before[name][topic.name]
        figures.live[name] = live_after[(name, topic.name)] - live_before[(name, topic.name)]
        for other in counts:
            delta = counts[other] - logged_before[name][other]
            if other != topic.name and delta:
                figures.other_reports[f"{name}@{other}"] = delta
    for name in SUBSCRIBERS[topic.name]:
        figures.latency_idle_s[name] = parameter_latency_s(monitor, name)
    monitor.node.destroy_publisher(publisher)  # its latched fuzz sample goes with it
    figures.running = session.running()
    return figures


#: Valid MapInfos of foreign sim instances announced one by one (each delivered: the flood's depth-8
#: reader drops most of a burst) after the map_info flood: more than every bounded map book holds
#: (``sim_identity.MAX_KNOWN_MAPS``), so the next episode shows whether the real sim's map survives.
FOREIGN_ANNOUNCEMENTS = 3 * MAX_KNOWN_MAPS
#: Pause after each paced announcement (s): long enough for the readers to take it.
ANNOUNCE_PAUSE_S = 0.05


def announce_foreign_maps(monitor: Any, publisher: Any, count: int, context: FuzzContext, grid: Any) -> int:
    """Publish ``count`` valid MapInfos of distinct foreign sim instances (half claim the real map's
    digest, half name maps of ``grid``'s size that never arrive), paced so that none is dropped;
    returns how many were sent."""
    from prophec_msgs_py.ros.adapter import string_msg

    for i in range(count):
        digest = context.map_digest if context.map_digest and i % 2 else format(i + 1, f"0{DIGEST_HEX_CHARS}x")
        info = messages.MapInfo(sim_instance=f"fuzz-foreign-{i}", house_id=context.house_id if i % 3 else "fuzz-other",
                                digest=digest, width=grid.width if grid is not None else 1,
                                height=grid.height if grid is not None else 1,
                                resolution_m=grid.resolution_m if grid is not None else 1.0)
        publisher.publish(string_msg(info))
        monitor.spin_for(ANNOUNCE_PAUSE_S)
    return count


def normal_request(episode_id: str) -> messages.SearchRequest:
    return messages.SearchRequest(episode_id=episode_id, target="book", method=Method.PROPHEC_DOMAIN,
                                  scenario=Scenario.PARTIALLY_OBSERVED, start_room="living_room0",
                                  planner=PlannerConfig(seed=3))


def run_fuzz(session: Any, per_topic: int, seed: int,
             fuzzed: Sequence[TopicSpec] = FUZZED_TOPICS,
             on_topic: Callable[[TopicFigures], None] | None = None) -> FuzzReport:
    """Episode on a clean start, every topic fuzzed, episode again; ``session`` is started and ready."""
    from prophec_sim.hardening.long_run import peak_rss_bytes
    from prophec_sim.nodes.suite import distinct_by_index

    counter = ErrorCounter()
    try:
        before = session.run_episode(normal_request("fuzz-before"))
        goals_before = [g.node_id for g in distinct_by_index(
            session.monitor.of(topics.LEAF_GOAL, messages.LeafGoal, "fuzz-before")).values()]
        session.forget()
        rss_before = {name: sample.rss_bytes for name, sample in session.samples().items()}
        tails = {name: LogTail(proc.log_path) for name, proc in session.processes.items()}
        context = FuzzContext(session.house.id, "fuzz-before", tuple(session.house.graph.nodes),
                              grid_digest(session.house.grid) if session.house.grid is not None else "")
        per: list[TopicFigures] = []
        for topic in fuzzed:
            figures = fuzz_topic(session, counter, tails, topic, per_topic, seed, context)
            per.append(figures)
            session.forget()
            if on_topic is not None:
                on_topic(figures)
            if not all(figures.running.values()):
                break
        after = session.run_episode(normal_request("fuzz-after"))
        goals_after = [g.node_id for g in distinct_by_index(
            session.monitor.of(topics.LEAF_GOAL, messages.LeafGoal, "fuzz-after")).values()]
        for tail in tails.values():
            tail.update()
        return FuzzReport(
            per_topic=per, before=before, after=after, same_goals=goals_before == goals_after,
            peak_rss_bytes={name: peak_rss_bytes(pid) for name, pid in session.pids().items()},
            rss_before_bytes=rss_before,
            rss_after_bytes={name: sample.rss_bytes for name, sample in session.samples().items()},
            crashes={name: tail.crashes for name, tail in tails.items()},
            running=session.running(), undecodable_reports=counter.undecodable,
        )
    finally:
        counter.close()


@bad_input_guard("prophec_fuzz")
def main(argv: Sequence[str] | None = None) -> int:
    parser = CliParser(prog="prophec_fuzz", description=__doc__.splitlines()[0])
    parser.add_argument("--per-topic", type=positive_int, default=10_000, help="messages per fuzzed topic")
    parser.add_argument("--seed", type=int, default=11)
    parser.add_argument("--topics", nargs="+", default=None, choices=[t.name.rsplit("/", 1)[-1] for t in FUZZED_TOPICS],
                        metavar="NAME", help="fuzz only these topics (last name part, e.g. map_info goal_ack)")
    parser.add_argument("--out", type=Path, default=None, help="folder for node logs (default: a temp folder)")
    args = parser.parse_args(argv)
    logging.basicConfig(level=logging.WARNING)

    from prophec_sim.hardening.long_run import SuiteSession
    from prophec_sim.nodes.ros_env import claim_domain, private_ros_environment

    out = args.out or Path(tempfile.mkdtemp(prefix="prophec-fuzz-"))
    domain, _lock = claim_domain()
    private_ros_environment(domain, out / "ros_log")
    session = SuiteSession(out / "node_logs", executor_params={"goal_wait_s": FUZZ_GOAL_WAIT_S},
                           monitor_name="prophec_fuzzer")
    try:
        session.start()
        if not session.wait_ready():
            print("nodes did not come up\n" + session.logs())
            return 1
        print(f"fuzzing on domain {domain}: {args.per_topic} messages per topic, seed {args.seed}, logs in {out}",
              flush=True)
        started = time.monotonic()
        fuzzed = [t for t in FUZZED_TOPICS if args.topics is None or t.name.rsplit("/", 1)[-1] in args.topics]
        report = run_fuzz(session, args.per_topic, args.seed, fuzzed,
                          on_topic=lambda f: print(f.line() + f"\n    kinds: {dict(f.kinds)}", flush=True))
        print(f"\nfuzz run: {time.monotonic() - started:.1f} s wall")
        for line in report.lines():
            print(line)
        ok = (report.before.correct and report.after.correct and all(report.running.values())
              and not any(report.crashes.values()))
        return 0 if ok else 1
    finally:
        session.close()


if __name__ == "__main__":
    sys.exit(main())

"""Live bag recorder and player (the rclpy side of ``prophec_sim.bags``).

Recorder: one raw (CDR bytes) subscription per topic, with the topic's QoS from
``prophec_msgs_py.topics`` (latched topics subscribed TRANSIENT_LOCAL so a late recorder still gets
their history) and a deep reader history, feeding a ``BagWriter``. A building's floor maps
(``/prophec/map/<floor_id>``, one topic per floor) are not a fixed list: while ``map`` is recorded,
the recorder reads every ``MapInfo`` and, for each floor one announces, adds that floor's topic to
the bag and subscribes to it. No race: a floor grid is latched (transient local, depth 1), so a
grid published before the subscription existed is still delivered to it. SIGINT/SIGTERM only set a stop
flag: the spin loop ends, the writer closes normally and the bag is complete. Once its
subscriptions exist, and whenever a subscription's matched publisher count changes, the recorder
writes its ready file (``prophec_sim.bags.readiness``) and logs ``matched N publisher(s) on TOPIC``,
so a launcher waits until the recorder hears the nodes before it starts an episode (a depth-1
latched topic such as the leaf goal keeps only its last message for a late subscriber).

Player: republishes a bag's messages as raw bytes with publishers carrying the topics' QoS, keeping
the recorded spacing (``--rate``, ``--start-offset``). ``lockstep`` holds back every message
recorded after the goal of decision k (that check's scene-graph delta and observation) until the
live planner has published its goal of decision k (``playback.lockstep_gates``), so a planner under
test that plans slower (or faster) than the recorded one still sees its inputs in the recorded
causal order; the live goals are compared with the recorded ones as they arrive.
"""

from __future__ import annotations

import importlib
import os
import signal
import subprocess
import sys
import time
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field, replace
from pathlib import Path
from typing import Any

import rclpy
from prophec_msgs_py.ros.adapter import MESSAGE_TYPES, qos_profile
from prophec_msgs_py.topics import EPISODE_HISTORY_DEPTH, QosSpec, TopicSpec
from rclpy.context import Context
from rclpy.duration import Duration
from rclpy.executors import SingleThreadedExecutor
from rclpy.signals import SignalHandlerOptions
from std_msgs.msg import String

from prophec_msgs_py import messages, topics
from prophec_sim.bags.playback import ScheduledMessage, StopFlag, lockstep_plan
from prophec_sim.bags.readiness import write_ready
from prophec_sim.bags.storage import (
    BagContents,
    BagError,
    BagMessage,
    BagWriter,
    in_namespace,
    select_topics,
    topic_spec,
)
from prophec_sim.processes.group import NodeProcess, ProcessGroup

RECORDER_NODE = "bag_recorder"
PLAYER_NODE = "bag_player"
#: Spin granularity of the record and play loops (s): how fast a stop signal takes effect.
SPIN_STEP_S = 0.05
#: QoS of a played topic that ``topics.py`` does not know (rosbag2's default: reliable, volatile, 10).
DEFAULT_PLAY_QOS = QosSpec(10)
#: How long lock-step play waits for the live planner's goal before giving up on lock-step (s).
DEFAULT_LOCKSTEP_TIMEOUT_S = 15.0
#: How long lock-step play waits for the matched readers to acknowledge a played request (s): discovery's
#: bound, as ``--wait-subscribers`` (the planner's side of the match can lag the player's).
DEFAULT_DELIVERY_TIMEOUT_S = 30.0
#: How long the player keeps its publishers after the last message (late subscribers of latched topics).
DEFAULT_LINGER_S = 1.0
#: Log line (start) of a recorder whose subscriptions exist and whose stop signals are handled.
READY_TEXT = "recorder ready"
#: File name suffix of a launched recorder's ready file (next to its log).
READY_FILE_SUFFIX = ".ready.json"
#: Most floor map topics one recording follows (the floors every sim on the domain announced):
#: ``messages.MAX_FLOORS`` per building, a few sims.
MAX_FLOOR_TOPICS = 64


def message_class(ros_type: str) -> type:
    """The rclpy message class of ``pkg/msg/Type``."""
    known = MESSAGE_TYPES.get(ros_type)
    if known is not None:
        return known
    package, _, name = ros_type.partition("/msg/")
    try:
        return getattr(importlib.import_module(f"{package}.msg"), name)
    except (ImportError, AttributeError, ValueError):
        raise BagError(f"message type {ros_type!r} is not installed (no {package}.msg.{name})") from None


def _init_context() -> Context:
    context = Context()
    rclpy.init(args=None, context=context, signal_handler_options=SignalHandlerOptions.NO)
    return context


# -- recorder ---------------------------------------------------------------------------------------


class BagRecorder:
    """Raw subscriptions on ``specs`` writing into ``writer``; ``poll`` flushes chunks and logs matches.

    With ``topics.MAP`` among ``specs`` every floor map a ``MapInfo`` announces is recorded too."""

    def __init__(self, context: Context, writer: BagWriter, specs: Sequence[TopicSpec]) -> None:
        self.namespace = writer.namespace  # the suite's: its nodes resolve prophec/... under it
        self.node = rclpy.create_node(RECORDER_NODE, namespace=self.namespace, context=context)
        self.writer = writer
        self._subscriptions: dict[str, Any] = {}
        self._matched: dict[str, int] = {}
        for spec in specs:
            self._subscribe(spec)
        self.floor_topics: list[str] = []  # floor map topics added because a MapInfo announced them
        if topics.MAP in specs:
            # Its own (decoding) subscription: floors are followed whether or not map_info is recorded.
            self.node.create_subscription(String, topics.MAP_INFO.resolved(self.namespace), self._on_map_info,
                                          qos_profile(topics.MAP_INFO.qos))

    def _subscribe(self, spec: TopicSpec) -> None:
        deep = spec.qos if spec.qos.depth >= EPISODE_HISTORY_DEPTH else replace(spec.qos, depth=EPISODE_HISTORY_DEPTH)
        name = spec.resolved(self.namespace)  # bags record full names (/robot1/prophec/... in /robot1)
        self._subscriptions[name] = self.node.create_subscription(
            message_class(spec.ros_type), name, self._writer_for(name), qos_profile(deep), raw=True,
        )
        self._matched[name] = 0

    def _on_map_info(self, msg: String) -> None:
        """A floor's MapInfo: record that floor's map topic from now on (its latched grid still comes)."""
        try:
            info = messages.decode(msg.data, messages.MapInfo)
        except messages.MessageError as exc:
            self.node.get_logger().warning(f"{topics.MAP_INFO.resolved(self.namespace)}: not a MapInfo, no floor "
                                           f"followed: {exc}")
            return
        if info.floor is None:
            return
        spec = topics.floor_map_topic(info.floor.floor_id)
        name = spec.resolved(self.namespace)
        if name in self._subscriptions:
            return
        if len(self.floor_topics) >= MAX_FLOOR_TOPICS:
            self.node.get_logger().warning(f"floor map {name} not recorded: the recorder follows at most "
                                           f"{MAX_FLOOR_TOPICS} floor map topics")
            return
        self.writer.add_topic(name, spec.ros_type, spec.qos)
        self._subscribe(spec)
        self.floor_topics.append(name)
        self.node.get_logger().info(f"recording floor map {name} (floor {info.floor.index + 1} of "
                                    f"{info.floor.count} announced by sim instance {info.sim_instance})")

    def _writer_for(self, topic: str) -> Callable[[bytes, Any], None]:
        def write(data: bytes, info: Any) -> None:
            stamp = int(info.get("received_timestamp", 0)) if isinstance(info, dict) else 0
            self.writer.write(topic, stamp if stamp > 0 else time.time_ns(), data)
        return write

    @property
    def matched(self) -> dict[str, int]:
        """Matched publishers per recorded topic, as of the last ``poll``."""
        return dict(self._matched)

    def poll(self) -> bool:
        """Flush a due chunk; log matched publisher counts that changed. True when one changed."""
        self.writer.flush_if_due()
        changed = False
        for name, sub in self._subscriptions.items():
            count = sub.get_publisher_count()
            if count != self._matched[name]:
                self._matched[name] = count
                changed = True
                self.node.get_logger().info(f"matched {count} publisher(s) on {name}")
        return changed

    def close(self) -> None:
        self.node.destroy_node()


def record(out: Path, topic_names: Sequence[str] = (), duration_s: float | None = None,
           report: Callable[[str], None] = print, stop: StopFlag | None = None,
           ready_file: Path | None = None, namespace: str = topics.ROOT_NAMESPACE) -> int:
    """Record until SIGINT/SIGTERM (or ``duration_s``); the bag is closed normally either way.

    ``stop``: a flag whose handlers the caller installed early (before importing rclpy).
    ``ready_file``: written once the subscriptions exist and whenever a matched count changes.
    ``namespace``: the suite's namespace (``-r __ns:=/robot1``); the topics are recorded under it."""
    specs = select_topics(topic_names, namespace)
    writer = BagWriter(out, specs, namespace=namespace)
    if stop is None:
        stop = StopFlag()
        restore = stop.install()
    else:
        restore = lambda: None  # noqa: E731 (the caller restores its own handlers)
    started = time.monotonic()
    try:
        with writer:
            context = _init_context()
            recorder: BagRecorder | None = None
            executor = SingleThreadedExecutor(context=context)
            try:
                recorder = BagRecorder(context, writer, specs)
                executor.add_node(recorder.node)
                recorder.poll()
                if ready_file is not None:
                    write_ready(ready_file, out, recorder.matched)
                recorder.node.get_logger().info(f"{READY_TEXT}: recording {len(specs)} topics under "
                                                f"{writer.namespace} to {out}")
                deadline = None if duration_s is None else started + duration_s
                while not stop and (deadline is None or time.monotonic() < deadline):
                    executor.spin_once(timeout_sec=SPIN_STEP_S)
                    if recorder.poll() and ready_file is not None:
                        write_ready(ready_file, out, recorder.matched)
            finally:
                executor.shutdown()
                if recorder is not None:
                    recorder.close()
                rclpy.try_shutdown(context=context)
    finally:
        restore()
    elapsed = time.monotonic() - started
    busy = sum(1 for n in writer.counts.values() if n)
    why = f"signal {signal.Signals(stop.signal).name}" if stop.signal else "duration reached"
    floors = len(writer.counts) - len(specs)
    report(f"wrote {writer.count} messages on {busy} of {len(writer.counts)} topics"
           f"{f' ({floors} floor maps)' if floors else ''} in {elapsed:.1f} s to {out} "
           f"({writer.size_bytes() / 1024:.1f} KiB); stopped by {why}")
    return 0


# -- player -----------------------------------------------------------------------------------------


@dataclass
class PlayReport:
    published: int = 0
    paused_s: float = 0.0
    live_goals: dict[tuple[str, int], str] = field(default_factory=dict)
    #: Episodes a live planner acknowledged (any status of theirs heard), in lock-step mode.
    live_requests: set[str] = field(default_factory=set)
    mismatches: list[str] = field(default_factory=list)
    lockstep_gave_up: str = ""


class BagPlayer:
    """Publishers for the played topics (QoS from ``topics.py``); optional live-goal tracking."""

    def __init__(self, context: Context, contents: BagContents, played: Sequence[str], lockstep: bool,
                 namespace: str = topics.ROOT_NAMESPACE) -> None:
        self.namespace = namespace
        self.node = rclpy.create_node(PLAYER_NODE, namespace=namespace, context=context)
        self.executor = SingleThreadedExecutor(context=context)
        self.executor.add_node(self.node)
        self.publishers: dict[str, Any] = {}
        for name in played:
            spec = topic_spec(name)  # floor maps too: latched depth 1, like the map
            qos = spec.qos if spec is not None else DEFAULT_PLAY_QOS
            full = in_namespace(name, namespace) if spec is not None else name  # other topics keep their names
            self.publishers[name] = self.node.create_publisher(
                message_class(contents.topic_types[name]), full, qos_profile(qos))
        self.contents = contents
        self.report = PlayReport()
        self.recorded_goals: dict[tuple[str, int], str] = {}
        if lockstep:
            for item in contents.on(topics.LEAF_GOAL.resolved()):
                try:
                    goal = messages.decode(item.text(), messages.LeafGoal)
                except messages.MessageError:
                    continue
                self.recorded_goals.setdefault((goal.episode_id, goal.decision_index), goal.node_id)
            spec = replace(topics.LEAF_GOAL.qos, depth=EPISODE_HISTORY_DEPTH)
            self.node.create_subscription(String, topics.LEAF_GOAL.resolved(namespace), self._on_goal,
                                          qos_profile(spec))
            self.node.create_subscription(String, topics.EPISODE_STATUS.resolved(namespace), self._on_status,
                                          qos_profile(topics.EPISODE_STATUS.qos))

    def _on_status(self, msg: String) -> None:
        try:
            status = messages.decode(msg.data, messages.EpisodeStatus)
        except messages.MessageError:
            return
        self.report.live_requests.add(status.episode_id)

    def _on_goal(self, msg: String) -> None:
        try:
            goal = messages.decode(msg.data, messages.LeafGoal)
        except messages.MessageError:
            return
        key = (goal.episode_id, goal.decision_index)
        if key in self.report.live_goals:
            return
        self.report.live_goals[key] = goal.node_id
        recorded = self.recorded_goals.get(key)
        if recorded is not None and recorded != goal.node_id:
            text = f"decision {goal.decision_index} of {goal.episode_id}: live planner chose {goal.node_id}, bag has {recorded}"
            self.report.mismatches.append(text)
            self.node.get_logger().warning(text)

    def spin_until(self, predicate: Callable[[], bool], until: float, stop: StopFlag) -> bool:
        while not stop:
            if predicate():
                return True
            remaining = until - time.monotonic()
            if remaining <= 0:
                return predicate()
            self.executor.spin_once(timeout_sec=min(SPIN_STEP_S, remaining))
        return False

    def wait_for_subscribers(self, count: int, timeout_s: float, stop: StopFlag) -> list[str]:
        """Names of played topics that still have fewer than ``count`` matched subscribers."""
        def lacking() -> list[str]:
            return [n for n, p in self.publishers.items() if p.get_subscription_count() < count]

        self.spin_until(lambda: not lacking(), time.monotonic() + timeout_s, stop)
        return lacking()

    def play(self, schedule: Sequence[ScheduledMessage], stop: StopFlag, lockstep_timeout_s: float | None,
             linger_s: float, delivery_timeout_s: float = DEFAULT_DELIVERY_TIMEOUT_S) -> PlayReport:
        report = self.report
        plan = (lockstep_plan(schedule, self.contents.messages) if lockstep_timeout_s is not None
                else [(item, None) for item in schedule])
        origin = time.monotonic()
        for item, gate in plan:
            if stop:
                break
            key = None if report.lockstep_gave_up else gate
            if key is not None and key not in report.live_goals:
                assert lockstep_timeout_s is not None
                waited_from = time.monotonic()
                ok = self.spin_until(lambda: key in report.live_goals, waited_from + lockstep_timeout_s, stop)
                report.paused_s += time.monotonic() - waited_from
                if not ok and not stop:
                    report.lockstep_gave_up = (f"no live goal for decision {key[1]} of {key[0]} within "
                                               f"{lockstep_timeout_s:.0f} s; playing on with the recorded timing")
                    self.node.get_logger().warning(report.lockstep_gave_up)
            due = origin + report.paused_s + item.at_s
            self.spin_until(lambda: False, due, stop)
            if stop:
                break
            self.publishers[item.message.topic].publish(item.message.data)
            report.published += 1
            if lockstep_timeout_s is not None and not report.lockstep_gave_up:
                self._wait_for_acknowledgement(item.message, lockstep_timeout_s, stop, delivery_timeout_s)
        self.spin_until(lambda: False, time.monotonic() + linger_s, stop)
        return report

    def _wait_for_acknowledgement(self, message: BagMessage, timeout_s: float, stop: StopFlag,
                                  delivery_timeout_s: float = DEFAULT_DELIVERY_TIMEOUT_S) -> None:
        """After a played search request, wait until the live planner acknowledges it (a status of its
        episode). Why: DDS discovery is matched from both sides separately, so a request writer can see
        the planner's reader before the planner's reader sees the writer; the snapshot played next would
        then reach the planner first, and an episode whose request comes ``request_wait_s`` after its
        graph fails. Waiting for the acknowledgement is the event that the request arrived.

        Two events, two bounds: first every matched reader acknowledges the request sample (the
        reliable writer's acks: the planner's side of discovery is done and the sample is there;
        ``delivery_timeout_s``, discovery's bound), then the planner's status (``timeout_s``, the
        lock-step bound on the planner's own work). On a loaded host the planner's side of discovery
        can take longer than a lock-step wait."""
        report = self.report
        if message.topic != topics.SEARCH_REQUEST.resolved():
            return
        try:
            episode_id = messages.decode(message.text(), messages.SearchRequest).episode_id
        except messages.MessageError:
            return
        waited_from = time.monotonic()
        publisher = self.publishers[message.topic]
        delivered = self.spin_until(lambda: publisher.wait_for_all_acked(Duration(seconds=0)),
                                    waited_from + delivery_timeout_s, stop)
        if not delivered and not stop:
            self.node.get_logger().warning(f"request {episode_id}: not every matched reader acknowledged it within "
                                           f"{delivery_timeout_s:.0f} s; waiting for the planner's status anyway")
        acked_at = time.monotonic()
        ok = self.spin_until(lambda: episode_id in report.live_requests, acked_at + timeout_s, stop)
        report.paused_s += time.monotonic() - waited_from
        if not ok and not stop:
            report.lockstep_gave_up = (f"no live planner acknowledged request {episode_id} within {timeout_s:.0f} s; "
                                       "playing on with the recorded timing")
            self.node.get_logger().warning(report.lockstep_gave_up)

    def close(self) -> None:
        self.executor.shutdown()
        self.node.destroy_node()


def play(contents: BagContents, schedule: Sequence[ScheduledMessage], played: Sequence[str],
         wait_subscribers: int = 0, wait_timeout_s: float = DEFAULT_DELIVERY_TIMEOUT_S,
         lockstep_timeout_s: float | None = None,
         linger_s: float = DEFAULT_LINGER_S, report: Callable[[str], None] = print,
         namespace: str | None = None) -> int:
    """Publish ``schedule``; exit code 0, or 1 when lock-step play saw live goals differ from the bag.

    ``namespace``: where the prophec topics are published (default: the namespace the bag was recorded in)."""
    stop = StopFlag()
    restore = stop.install()
    context = _init_context()
    player: BagPlayer | None = None
    try:
        player = BagPlayer(context, contents, played, lockstep_timeout_s is not None,
                           contents.namespace if namespace is None else namespace)
        if wait_subscribers > 0:
            lacking = player.wait_for_subscribers(wait_subscribers, wait_timeout_s, stop)
            if lacking:
                report(f"warning: fewer than {wait_subscribers} subscriber(s) after {wait_timeout_s:.0f} s on "
                       f"{', '.join(lacking)}; playing anyway")
        started = time.monotonic()
        result = player.play(schedule, stop, lockstep_timeout_s, linger_s, delivery_timeout_s=wait_timeout_s)
    finally:
        if player is not None:
            player.close()
        rclpy.try_shutdown(context=context)
        restore()
    report(f"published {result.published} of {len(schedule)} messages on {len(played)} topics in "
           f"{time.monotonic() - started:.1f} s" + (f" (paused {result.paused_s:.1f} s for lock-step)"
                                                     if lockstep_timeout_s is not None else "")
           + (f"; stopped by signal {signal.Signals(stop.signal).name}" if stop.signal else ""))
    if lockstep_timeout_s is None:
        return 0
    compared = [key for key in result.live_goals if key in player.recorded_goals]
    report(f"lock-step: the live planner published {len(result.live_goals)} goals; {len(compared) - len(result.mismatches)} "
           f"of {len(player.recorded_goals)} recorded goals matched")
    for text in result.mismatches:
        report(f"  MISMATCH {text}")
    if result.lockstep_gave_up:
        report(f"  {result.lockstep_gave_up}")
    return 1 if result.mismatches else 0


# -- launching a recorder process -------------------------------------------------------------------


@dataclass
class CommandProcess(NodeProcess):
    """A ``NodeProcess`` started from an explicit command line (the bag CLI is not a ``--ros-args`` node)."""

    argv: Sequence[str] = ()
    #: The recorder's ready file (``prophec_bag record --ready-file``), for ``readiness.wait_recorder``.
    ready_file: Path | None = None

    def start(self) -> CommandProcess:
        env = dict(os.environ, PYTHONUNBUFFERED="1")
        self.log_path.parent.mkdir(parents=True, exist_ok=True)
        self._log = open(self.log_path, "ab")  # noqa: SIM115 (closed in stop)
        self.process = subprocess.Popen(list(self.argv), stdout=self._log, stderr=subprocess.STDOUT, env=env)
        return self

    def returncode(self) -> int | None:
        return None if self.process is None else self.process.poll()


def recorder_command(out: Path, topic_names: Sequence[str] = (), duration_s: float | None = None,
                     ready_file: Path | None = None, namespace: str = topics.ROOT_NAMESPACE) -> list[str]:
    argv = [sys.executable, "-m", "prophec_sim.bags.cli", "record", str(out)]
    if namespace != topics.ROOT_NAMESPACE:
        argv += ["--namespace", namespace]
    if topic_names:
        argv += ["--topics", *topic_names]
    if duration_s is not None:
        argv += ["--duration", str(duration_s)]
    if ready_file is not None:
        argv += ["--ready-file", str(ready_file)]
    return argv


def recorder_process(out: Path, log_path: Path, topic_names: Sequence[str] = (),
                     duration_s: float | None = None, namespace: str = topics.ROOT_NAMESPACE) -> CommandProcess:
    """A (not yet started) ``prophec_bag record`` process whose ready file sits next to its log."""
    ready_file = log_path.with_name(log_path.stem + READY_FILE_SUFFIX)
    ready_file.unlink(missing_ok=True)  # a file left by an earlier run must not look like this recorder's
    return CommandProcess("prophec_sim.bags.cli", log_path, ready_file=ready_file,
                          argv=recorder_command(out, topic_names, duration_s, ready_file, namespace))


def start_recorder(group: ProcessGroup, out: Path, topic_names: Sequence[str] = (), name: str = "bag_recorder",
                   namespace: str = topics.ROOT_NAMESPACE) -> CommandProcess:
    """Start ``prophec_bag record`` as a member of ``group`` (stopped with the group, SIGINT first);
    wait for it with ``prophec_sim.bags.readiness.wait_recorder``."""
    index = sum(1 for n in group.nodes if n.log_path.stem.startswith(name))
    process = recorder_process(out, group.log_dir / f"{name}-{index}.log", topic_names,
                               namespace=namespace).start()
    group.nodes.append(process)
    return process

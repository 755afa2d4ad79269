"""Watch the prophec node suite from a monitor node living in the calling process.

Why one module: the demo, the topic-level tests and the evaluation's ``--via-ros`` talk to the
suite's nodes the same way (the processes themselves are started by ``prophec_sim.processes.group``).
The monitor has a private rclpy ``Context``.
"""

from __future__ import annotations

import time
from collections.abc import Callable, Iterable
from typing import Any

import rclpy
from rclpy.context import Context
from rclpy.executors import SingleThreadedExecutor
from std_msgs.msg import String

from prophec_msgs_py import messages, topics
from prophec_msgs_py.ros.adapter import configure_security, make_publisher, make_subscription, string_msg
from prophec_msgs_py.scene_graph import Point
from prophec_sim.processes.group import starting_nodes

#: How long goals and observations may trail an episode's terminal status (s).
TRAILING_MESSAGE_TIMEOUT_S = 5.0
#: Probe spin granularity (s).
SPIN_STEP_S = 0.05
#: Longest start-up of the started nodes a wait does not count (s): a guard for a node that hangs
#: while starting; a start-up on a 2-core host shared by 8 test runs took up to about 60 s.
START_UP_LIMIT_S = 300.0


class SuiteMonitor:
    """An rclpy node (private Context) that talks to the suite: the demo's console and the tests' probe.

    It subscribes to every JSON topic, decodes with the contract and keeps everything it received.
    With ``security`` it is a signed participant like a client (``configure_security``).
    """

    def __init__(self, name: str = "prophec_probe", namespace: str = topics.ROOT_NAMESPACE,
                 security: Any = None) -> None:
        """``security`` (a ``SecurityConfig`` with ``secure`` on) makes the monitor sign what it sends
        and verify what it receives; its own rejections are kept in ``rejections`` (not reported)."""
        self.context = Context()
        rclpy.init(context=self.context)
        self.node = rclpy.create_node(name, namespace=topics.validate_namespace(namespace), context=self.context)
        self.rejections: list[tuple[str, Any]] = []
        if security is not None:
            configure_security(self.node, security, lambda topic, error, _text: self.rejections.append((topic, error)))
        self.executor = SingleThreadedExecutor(context=self.context)
        self.executor.add_node(self.node)
        self.received: dict[str, list[Any]] = {}
        self.raw: dict[str, list[Any]] = {}
        self._publishers: dict[str, Any] = {}
        watched = (topics.EPISODE_STATUS, topics.LEAF_GOAL, topics.OBSERVATION, topics.ERRORS,
                   topics.ARRIVAL, topics.SCENE_GRAPH, topics.SNAPSHOT_REQUEST, topics.MAP_INFO, topics.GOAL_ACK)
        self._subscriptions: dict[str, Any] = {}
        for topic in watched:
            self.received[topic.name] = []
            self._subscriptions[topic.name] = make_subscription(
                self.node, topic, self._collector(topic.name), min_depth=topics.EPISODE_HISTORY_DEPTH)
        for topic in (topics.MAP, topics.PATH, topics.GOAL_POSE, topics.MARKERS_BELIEF, topics.MARKERS_SCENE_GRAPH,
                      topics.ROBOT_POSE):
            self.raw[topic.name] = []
            make_subscription(self.node, topic, self._raw_collector(topic.name), min_depth=topics.EPISODE_HISTORY_DEPTH)

    def _collector(self, name: str) -> Callable[[String], None]:
        def collect(msg: String) -> None:
            try:
                self.received[name].append(messages.decode(msg.data))
            except messages.MessageError as exc:  # our own injected garbage comes back too
                self.received[name].append(exc)
        return collect

    def _raw_collector(self, name: str) -> Callable[[Any], None]:
        return lambda msg: self.raw[name].append(msg)

    def publisher(self, topic: topics.TopicSpec) -> Any:
        if topic.name not in self._publishers:
            self._publishers[topic.name] = make_publisher(self.node, topic)
        return self._publishers[topic.name]

    def publish(self, topic: topics.TopicSpec, payload: Any) -> None:
        self.publisher(topic).publish(string_msg(payload))

    def publish_text(self, topic: topics.TopicSpec, text: str) -> None:
        msg = String()
        msg.data = text
        self.publisher(topic).publish(msg)

    def spin_for(self, seconds: float) -> None:
        end = time.monotonic() + seconds
        while time.monotonic() < end:
            self.executor.spin_once(timeout_sec=SPIN_STEP_S)

    def spin_until(self, predicate: Callable[[], Any], timeout_s: float) -> Any:
        """Spin until ``predicate()`` is truthy (returned) or the timeout passes (returns None).

        The timeout counts only while no node of an open ``ProcessGroup`` is starting
        (``processes.group.starting_nodes``, at most ``START_UP_LIMIT_S`` more): a loaded host may
        spend longer importing and configuring a node than any discovery deadline, and the wait is
        for the node's traffic, which can only begin once it is up."""
        left_s = timeout_s
        last = time.monotonic()
        limit = last + timeout_s + START_UP_LIMIT_S
        while True:
            value = predicate()
            if value:
                return value
            now = time.monotonic()
            if not starting_nodes():
                left_s -= now - last
            last = now
            if left_s <= 0 or now >= limit:
                return predicate() or None
            self.executor.spin_once(timeout_sec=SPIN_STEP_S)

    def wait_for_publishers(self, topic: topics.TopicSpec, count: int, timeout_s: float) -> bool:
        """Whether at least ``count`` writers have matched this monitor's reader of ``topic`` (spinning
        at most ``timeout_s``). Why: a depth-1 latched topic (``leaf_goal``) gives a reader that matches
        late only the writer's last sample, so a monitor that must see every goal waits for the match."""
        sub = self._subscriptions[topic.name]
        return bool(self.spin_until(lambda: sub.get_publisher_count() >= count, timeout_s))

    def wait_for_suite(self, subscribers: int, timeout_s: float) -> bool:
        """Whether ``subscribers`` nodes subscribe to the request, the planner's goal writer has
        matched this monitor and no started node is still starting (spinning at most ``timeout_s``):
        what a monitor that reports every goal of an episode needs before it sends the request (a
        planner still loading its ``preload_priors`` would queue the first decision behind them)."""
        requests, goals = self.publisher(topics.SEARCH_REQUEST), self._subscriptions[topics.LEAF_GOAL.name]
        return bool(self.spin_until(lambda: requests.get_subscription_count() >= subscribers
                                    and goals.get_publisher_count() >= 1 and not starting_nodes(), timeout_s))

    def wait_for_subscribers(self, topic: topics.TopicSpec, count: int, timeout_s: float) -> bool:
        pub = self.publisher(topic)
        return bool(self.spin_until(lambda: pub.get_subscription_count() >= count, timeout_s))

    def of(self, topic: topics.TopicSpec, kind: type | None = None, episode_id: str | None = None) -> list[Any]:
        items = self.received[topic.name]
        if kind is not None:
            items = [m for m in items if isinstance(m, kind)]
        if episode_id is not None:
            items = [m for m in items if getattr(m, "episode_id", None) == episode_id]
        return items

    def terminal_status(self, episode_id: str) -> Any:
        for status in reversed(self.of(topics.EPISODE_STATUS, messages.EpisodeStatus, episode_id)):
            if status.state.terminal:
                return status
        return None

    def wait_for_episode(self, episode_id: str, timeout_s: float,
                         trailing_s: float = TRAILING_MESSAGE_TIMEOUT_S) -> Any:
        """The episode's terminal status (None on timeout), once the goals and observations of all its
        decisions, and the scene-graph updates those observations name (``graph_seq``), have arrived
        too (they travel on other topics and may be processed after the status; at most
        ``trailing_s`` more)."""
        status = self.spin_until(lambda: self.terminal_status(episode_id), timeout_s)
        if status is not None:
            def complete() -> bool:
                goals = distinct_by_index(self.of(topics.LEAF_GOAL, messages.LeafGoal, episode_id))
                observations = distinct_by_index(self.of(topics.OBSERVATION, messages.Observation, episode_id))
                if min(len(goals), len(observations)) < status.decisions:
                    return False
                seqs = {u.seq for u in self.of(topics.SCENE_GRAPH, messages.SceneGraphUpdate, episode_id)}
                return all(o.graph_seq in seqs for o in observations.values() if o.graph_seq)

            self.spin_until(complete, trailing_s)
        return status

    def reports_of(self, node: str) -> list[messages.ErrorReport]:
        """The ``ErrorReport``s node ``node`` published on /prophec/errors, received so far."""
        return [r for r in self.of(topics.ERRORS, messages.ErrorReport) if r.node == node]

    def wait_for_report(self, node: str, predicate: Callable[[messages.ErrorReport], bool],
                        timeout_s: float = TRAILING_MESSAGE_TIMEOUT_S) -> list[messages.ErrorReport]:
        """``reports_of(node)``, once one of them satisfies ``predicate`` (spinning at most ``timeout_s``).

        Why: a node publishes the report before the status that follows from it (the planner's
        FAILED on a changed house), but on another topic. When both samples wait in this monitor
        together (a loaded machine), the status subscription, created first, is served first, so a
        ``spin_until`` on the status returns with the report still queued: read after it without
        spinning on, /prophec/errors looks empty.
        """
        self.spin_until(lambda: any(predicate(r) for r in self.reports_of(node)), timeout_s)
        return self.reports_of(node)

    def paths(self) -> list[tuple[Point, ...]]:
        """The A* paths the executor published, in order, as map-frame points."""
        return [tuple((p.pose.position.x, p.pose.position.y) for p in msg.poses) for msg in self.raw[topics.PATH.name]]

    def close(self) -> None:
        self.executor.shutdown()
        self.node.destroy_node()
        rclpy.try_shutdown(context=self.context)


def distinct_by_index(items: Iterable[Any]) -> dict[int, Any]:
    """First message per decision_index (restarted nodes republish latched values)."""
    out: dict[int, Any] = {}
    for item in items:
        out.setdefault(item.decision_index, item)
    return dict(sorted(out.items()))

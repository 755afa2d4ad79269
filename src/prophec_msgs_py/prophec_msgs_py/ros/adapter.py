"""rclpy helpers shared by every prophec node (QoS, parameters, errors, conversions, main loop).

Why one module: QoS, parameter declaration, error reporting, message conversions and the process
main loop are the same in the sim, executor and planner nodes; writing them once keeps the nodes
to their logic and keeps the Jazzy idioms (signal handling, try_shutdown) in one place.
"""

from __future__ import annotations

import array
import inspect
from collections import deque
import math
import signal
import sys
import typing
from collections.abc import Callable, Sequence
from dataclasses import MISSING, fields, replace
from typing import Any, TypeVar

import numpy as np
import rclpy
from geometry_msgs.msg import PoseStamped
from nav_msgs.msg import OccupancyGrid as GridMsg
from nav_msgs.msg import Path as PathMsg
from rcl_interfaces.msg import (
    FloatingPointRange,
    IntegerRange,
    ParameterDescriptor,
    ParameterType,
    SetParametersResult,
)
from rclpy.exceptions import InvalidParameterTypeException, InvalidParameterValueException
from rclpy.executors import ExternalShutdownException, SingleThreadedExecutor
from rclpy.impl.implementation_singleton import rclpy_implementation
from rclpy.node import Node
from rclpy.duration import Duration
from rclpy.qos import DurabilityPolicy, HistoryPolicy, LivelinessPolicy, QoSProfile, ReliabilityPolicy
from rclpy.signals import SignalHandlerOptions
from std_msgs.msg import String
from visualization_msgs.msg import MarkerArray

from prophec_msgs_py import messages
from prophec_msgs_py.occupancy_grid import OccupancyGrid, grid_of_map_message
from prophec_msgs_py.ros import process_memory
from prophec_msgs_py.ros.message_security import (
    SECURITY_ATTRIBUTE,
    MessageSecurity,
    RejectHandler,
    rejection_reason,
    sealed_topic,
    security_of,
)
from prophec_msgs_py.scene_graph import Point
from prophec_msgs_py.sim_identity import grid_digest
from prophec_msgs_py.topics import (
    CANCEL_REQUEST,
    EPISODE_HISTORY_DEPTH,
    EPISODE_STATUS,
    ERRORS,
    MAP_FRAME_ID,
    Durability,
    QosSpec,
    Reliability,
    TopicSpec,
)


T = TypeVar("T")

#: Exit code of a node that refused to start (bad parameters, unreadable house file).
EXIT_BAD_CONFIG = 2
#: nav_msgs/OccupancyGrid cell values written for free and occupied cells (percent occupancy).
GRID_FREE_VALUE = 0
GRID_OCCUPIED_VALUE = 100
#: Longest excerpt of a rejected payload copied into an ErrorReport (characters).
ERROR_EXCERPT_CHARS = 200
#: Default seconds a receiver waits for a scene-graph version it knows it needs before asking the
#: sim for a snapshot (and again every such period while it still waits).
DEFAULT_SNAPSHOT_WAIT_S = 2.0

#: ROS message classes by the type names used in ``prophec_msgs_py.topics``.
MESSAGE_TYPES: dict[str, type] = {
    "std_msgs/msg/String": String,
    "nav_msgs/msg/OccupancyGrid": GridMsg,
    "nav_msgs/msg/Path": PathMsg,
    "geometry_msgs/msg/PoseStamped": PoseStamped,
    "visualization_msgs/msg/MarkerArray": MarkerArray,
}


class NodeConfigError(ValueError):
    """A node parameter is invalid; the node refuses to start (exit code ``EXIT_BAD_CONFIG``)."""


# -- QoS, publishers, subscriptions ---------------------------------------------------------------


def qos_profile(spec: QosSpec) -> QoSProfile:
    liveliness = {} if not spec.liveliness_lease_s else {
        "liveliness": LivelinessPolicy.AUTOMATIC,
        "liveliness_lease_duration": Duration(nanoseconds=int(spec.liveliness_lease_s * NS_PER_S))}
    return QoSProfile(
        **liveliness,
        history=HistoryPolicy.KEEP_LAST,
        depth=spec.depth,
        reliability=(
            ReliabilityPolicy.RELIABLE if spec.reliability is Reliability.RELIABLE else ReliabilityPolicy.BEST_EFFORT
        ),
        durability=(
            DurabilityPolicy.TRANSIENT_LOCAL
            if spec.durability is Durability.TRANSIENT_LOCAL
            else DurabilityPolicy.VOLATILE
        ),
    )


def make_publisher(node: Node, topic: TopicSpec):  # noqa: ANN201 (rclpy Publisher)
    """A publisher with the topic's QoS; with the node's message security on (``configure_security``)
    a JSON topic's publisher seals every message in a signed envelope (``message_security``)."""
    publisher = node.create_publisher(MESSAGE_TYPES[topic.ros_type], topic.name, qos_profile(topic.qos))
    security = security_of(node)
    return security.seal(publisher) if security is not None and sealed_topic(topic) else publisher


def takes_message_info(callback: Callable[..., None]) -> bool:
    """Whether rclpy hands ``callback`` the MessageInfo too: it does when the callback cannot take one
    argument but takes two (rclpy's own test, ``Subscription.callback``), so a wrapper must keep both."""
    signature = inspect.signature(callback)
    try:
        signature.bind(object())
        return False
    except TypeError:
        pass
    try:
        signature.bind(object(), object())
        return True
    except TypeError:
        return False


def make_subscription(  # noqa: ANN201 (rclpy Subscription)
    node: Node, topic: TopicSpec, callback: Callable[..., None], min_depth: int = 0, event_callbacks: Any = None
):
    """Subscribe with the topic's reader QoS (``TopicSpec.reader_qos``); ``min_depth`` deepens the
    reader's history (a monitor that must see every message of a topic, even when it spins late).
    With the node's message security on, a JSON topic's envelopes are opened first: ``callback`` gets
    the verified payload, and a rejected message is reported and never reaches it."""
    # A reader requests the writer's liveliness lease: with an infinite requested lease no liveliness
    # events reached SimPresence here (a second sim went unnoticed), with the writer's lease they do.
    qos = topic.reader_qos
    spec = qos if qos.depth >= min_depth else replace(qos, depth=min_depth)
    security = security_of(node)
    if security is not None and sealed_topic(topic):  # only verified payloads reach ``callback``
        callback = security.opener(topic, node.resolve_topic_name(topic.name), callback,
                                   takes_message_info(callback))
    return node.create_subscription(MESSAGE_TYPES[topic.ros_type], topic.name, callback, qos_profile(spec),
                                    event_callbacks=event_callbacks)


#: Nanoseconds per second (rclpy times are integer nanoseconds).
NS_PER_S = 1_000_000_000


def clock_s(node: Node) -> float:
    """The node clock in seconds: ROS time, which is ``/clock`` under ``use_sim_time:=true``.

    Why not ``time.monotonic``: driving, waits and timeouts must follow simulated time when a
    simulator or ``ros2 bag play --clock`` drives it (and stop when it is paused)."""
    return node.get_clock().now().nanoseconds / NS_PER_S


def string_msg(payload: Any) -> String:
    """A std_msgs/String carrying ``payload`` encoded by the contract."""
    msg = String()
    msg.data = messages.encode(payload)
    return msg


# -- parameters from a frozen config dataclass ------------------------------------------------------


def _field_type(cls: type, name: str) -> type:
    hints = typing.get_type_hints(cls)
    kind = hints[name]
    if kind not in (int, float, str, bool):
        raise TypeError(f"{cls.__name__}.{name}: parameter type {kind!r} is not int, float, str or bool")
    return kind


#: ROS parameter types of the config field types.
PARAMETER_TYPES: dict[type, int] = {
    bool: ParameterType.PARAMETER_BOOL,
    int: ParameterType.PARAMETER_INTEGER,
    float: ParameterType.PARAMETER_DOUBLE,
    str: ParameterType.PARAMETER_STRING,
}
#: Field metadata keys read by ``declare_config``: the description, an inclusive ``(low, high)``
#: range (published in the descriptor, so ``ros2 param describe`` shows it and rclpy enforces it),
#: and ``runtime`` (True: a change while the node runs is applied; otherwise the parameter is read-only).
DESCRIPTION_KEY = "description"
RANGE_KEY = "range"
RUNTIME_KEY = "runtime"
#: Node attribute holding the on-set-parameters callback ``declare_config`` registered.
CONFIG_CALLBACK_ATTRIBUTE = "_prophec_config_callback"


def parameter_descriptor(f: Any, kind: type, changeable: bool) -> ParameterDescriptor:
    """The typed descriptor of config field ``f`` (type, description, range, read-only flag)."""
    descriptor = ParameterDescriptor(
        name=f.name, type=PARAMETER_TYPES[kind], description=str(f.metadata.get(DESCRIPTION_KEY, "")),
        read_only=not changeable,
    )
    bounds = f.metadata.get(RANGE_KEY)
    if bounds is not None:
        low, high = bounds
        if kind is float:
            descriptor.floating_point_range = [FloatingPointRange(from_value=float(low), to_value=float(high), step=0.0)]
        elif kind is int:
            descriptor.integer_range = [IntegerRange(from_value=int(low), to_value=int(high), step=0)]
    return descriptor


def _validated(cls: type[T], values: dict[str, Any]) -> T:
    config = cls(**values)
    validate = getattr(config, "validate", None)
    if callable(validate):
        validated = validate()
        config = validated if validated is not None else config
    return config


def declare_config(node: Node, cls: type[T], on_change: Callable[[T], None] | None = None) -> T:
    """Declare one typed ROS parameter per field of the frozen dataclass ``cls`` and build it from them.

    Each parameter gets its type, description, range (field metadata ``range``) and a read-only flag:
    only fields marked ``runtime`` are changeable, and only when the node passes ``on_change``. A
    change (``ros2 param set``) is checked by rclpy (type, range, read-only), then the whole config is
    rebuilt and validated; it is applied (``on_change(new_config)``) or rejected with the reason.
    A bad start value raises ``NodeConfigError`` naming the parameter.
    """
    values: dict[str, Any] = {}
    names = []
    for f in fields(cls):  # type: ignore[arg-type]
        kind = _field_type(cls, f.name)
        default = f.default if f.default is not MISSING else kind()
        changeable = bool(f.metadata.get(RUNTIME_KEY)) and on_change is not None
        if node.has_parameter(f.name):  # configured again after a lifecycle cleanup: keep the value
            values[f.name] = node.get_parameter(f.name).value
            names.append(f.name)
            continue
        try:
            node.declare_parameter(f.name, default, parameter_descriptor(f, kind, changeable))
        except InvalidParameterTypeException as exc:
            raise NodeConfigError(f"parameter {f.name!r}: {exc} (a {kind.__name__}"
                                  f"{', e.g. 1.0 not 1' if kind is float else ''})") from None
        except InvalidParameterValueException as exc:
            raise NodeConfigError(f"parameter {f.name!r}: {exc}") from None
        values[f.name] = node.get_parameter(f.name).value
        names.append(f.name)
    try:
        config = _validated(cls, values)
    except (ValueError, TypeError) as exc:
        raise NodeConfigError(f"invalid parameters for {node.get_name()}: {exc}") from exc
    if on_change is not None:
        current = [config]

        def on_set(params: list[Any]) -> SetParametersResult:
            changes = {p.name: p.value for p in params if p.name in names}
            if not changes:
                return SetParametersResult(successful=True)
            try:
                candidate = _validated(cls, {**{n: getattr(current[0], n) for n in names}, **changes})
            except (ValueError, TypeError) as exc:
                node.get_logger().warning(f"parameter change {changes} rejected: {exc}")
                return SetParametersResult(successful=False, reason=str(exc))
            current[0] = candidate
            on_change(candidate)
            node.get_logger().info(f"parameters changed: {changes}")
            return SetParametersResult(successful=True)

        previous = getattr(node, CONFIG_CALLBACK_ATTRIBUTE, None)
        if previous is not None:  # a second configure replaces the first one's callback
            node.remove_on_set_parameters_callback(previous)
        setattr(node, CONFIG_CALLBACK_ATTRIBUTE, node.add_on_set_parameters_callback(on_set))
    return config


# -- error reporting ----------------------------------------------------------------------------------


class ErrorReporter:
    """Logs a rejected input and publishes an ``ErrorReport`` on /prophec/errors.

    Why both: the log is for the operator, the topic is for tests and supervisors; neither stops the
    node, whose state stays as it was before the bad message.
    """

    def __init__(self, node: Node, errors_topic: TopicSpec) -> None:
        self._node = node
        self._publisher = make_publisher(node, errors_topic)
        self.count = 0

    def report(self, topic: str, reason: str, excerpt: str | bytes = "") -> None:
        if isinstance(excerpt, bytes):
            excerpt = excerpt.decode("utf-8", errors="replace")
        self.count += 1
        self._node.get_logger().error(f"rejected message on {topic}: {reason}")
        report = messages.ErrorReport.about(self._node.get_name(), topic, reason, excerpt[:ERROR_EXCERPT_CHARS])
        self._publisher.publish(string_msg(report))

    def decode(self, topic: str, text: str, expected: type[T]) -> T | None:
        """Decode ``text`` with the contract; on ``MessageError`` report it and return None."""
        try:
            return messages.decode(text, expected)
        except messages.MessageError as exc:
            self.report(topic, str(exc), text)
            return None


# -- message security (signed envelopes) ------------------------------------------------------------


def configure_security(node: Node, config: Any = None, on_reject: RejectHandler | None = None
                       ) -> MessageSecurity | None:
    """Turn the node's message security on or off, before it makes any publisher or subscription.

    ``config`` (a ``security.node_security.SecurityConfig``) defaults to the node's parameters
    ``secure``, ``keystore``, ``enclave``, ``max_message_age_s`` and ``max_clock_ahead_s``, declared
    here. With ``secure`` on, the enclave's key and the keystore's CAs load once, now; every JSON
    message the node publishes is signed and every one it receives is verified. A rejection goes to
    ``on_reject``, by default an ``ErrorReport`` on ``errors`` whose reason names the check that failed
    and ends with the node's tally. A bad keystore or enclave raises ``NodeConfigError`` naming it.
    Returns the node's ``MessageSecurity`` (None: off, the wire format is plain prophec JSON).
    """
    from prophec_msgs_py.security.errors import KeystoreError
    from prophec_msgs_py.security.node_security import NodeSecurity, SecurityConfig

    if config is None:
        config = declare_config(node, SecurityConfig)
    setattr(node, SECURITY_ATTRIBUTE, None)
    try:
        security = NodeSecurity.configure(config, node.get_name(), node.get_namespace(),
                                          node.context.get_domain_id())
    except KeystoreError as exc:
        raise NodeConfigError(f"message security of {node.get_name()}: {exc}") from None
    if security is None:
        return None
    link = MessageSecurity(security)
    setattr(node, SECURITY_ATTRIBUTE, link)
    if on_reject is None:
        reporter = ErrorReporter(node, ERRORS)  # made after the link: its reports are signed too

        def on_reject(topic: str, error: Any, text: str) -> None:
            reporter.report(topic, rejection_reason(error, link.tally), text)

    link.on_reject = on_reject
    node.get_logger().info(f"message security on: signing as {security.key.enclave}, verifying against "
                           f"{security.config.keystore} (authentication only: messages are not encrypted)")
    return link


# -- cancel requests ------------------------------------------------------------------------------------


#: Cancelled episode ids a node remembers (oldest forgotten first): a cancel may arrive before its
#: request (latched topics after a restart), so the id is kept until the request comes.
MAX_CANCELLED_EPISODES = 64


class CancelWatch:
    """Subscribes to ``cancel_request`` and remembers which episodes were cancelled (bounded); ``send``
    cancels an episode this node cannot serve.

    Why one helper: the planner, executor and sim honour a cancel the same way (check ``cancelled``
    before acting on an episode); ``on_cancel`` lets a node stop at once (the executor's drive). Why a
    node sends cancels: an episode it cannot serve (the sim refuses the request's start room, a floor
    plan never comes, the node is deactivated or stopped) must end at once, and the cancel is the one
    message every node already honours; the planner, which owns the status, ends the episode FAILED
    naming the requester and reason, once (a cancel of an episode that already ended is a no-op).
    """

    def __init__(self, node: Node, reporter: ErrorReporter,
                 on_cancel: Callable[[messages.CancelRequest], None] | None = None, sends: bool = True) -> None:
        """``sends`` False: the node only honours cancels (no cancel writer, which its permissions may
        not allow; ``send`` then raises)."""
        self._node = node
        self._reporter = reporter
        self._on_cancel = on_cancel
        self._ids: deque[str] = deque(maxlen=MAX_CANCELLED_EPISODES)
        self.requests: dict[str, messages.CancelRequest] = {}
        self.publisher = make_publisher(node, CANCEL_REQUEST) if sends else None
        make_subscription(node, CANCEL_REQUEST, self._on_message)

    def cancelled(self, episode_id: str) -> messages.CancelRequest | None:
        """The cancel request of ``episode_id`` (None when it was not cancelled)."""
        return self.requests.get(episode_id)

    def send(self, episode_id: str, reason: str) -> None:
        """Cancel ``episode_id`` in the name of this node: honoured here at once (its own sample comes
        back later, or never while the node is inactive), published for the others."""
        if self.publisher is None:
            raise RuntimeError(f"{self._node.get_name()} honours cancels but sends none (CancelWatch sends=False)")
        request = messages.CancelRequest(episode_id=episode_id, requester=self._node.get_name(), reason=reason)
        self._node.get_logger().warning(f"ending episode {episode_id}: {reason}")
        self.publisher.publish(string_msg(request))
        self._record(request)

    def _on_message(self, msg: String) -> None:
        request = self._reporter.decode(CANCEL_REQUEST.name, msg.data, messages.CancelRequest)
        if request is not None:
            self._record(request)

    def _record(self, request: messages.CancelRequest) -> None:
        if request.episode_id in self.requests:
            return
        if len(self._ids) == self._ids.maxlen:
            self.requests.pop(self._ids[0], None)
        self._ids.append(request.episode_id)
        self.requests[request.episode_id] = request
        self._node.get_logger().info(f"episode {request.episode_id}: {request.summary()}")
        if self._on_cancel is not None:
            self._on_cancel(request)


class EpisodeEnds:
    """Subscribes to ``episode_status`` and remembers which episodes ended (bounded).

    Why: the planner owns the episode state; the sim and executor need it only to tell a new request
    that preempts a running episode (the robot starts where it is) from one after an ended episode.
    """

    def __init__(self, node: Node, reporter: ErrorReporter) -> None:
        self._reporter = reporter
        self._ids: deque[str] = deque(maxlen=MAX_CANCELLED_EPISODES)
        make_subscription(node, EPISODE_STATUS, self._on_message)

    def ended(self, episode_id: str) -> bool:
        return episode_id in self._ids

    def _on_message(self, msg: String) -> None:
        status = self._reporter.decode(EPISODE_STATUS.name, msg.data, messages.EpisodeStatus)
        if status is not None and status.state.terminal and status.episode_id not in self._ids:
            self._ids.append(status.episode_id)


# -- map, pose and path conversions ---------------------------------------------------------------------


def grid_to_msg(grid: OccupancyGrid, stamp: Any = None) -> GridMsg:
    """Our ``OccupancyGrid`` as nav_msgs/OccupancyGrid (same row-major layout, row 0 = lowest y)."""
    msg = GridMsg()
    msg.header.frame_id = MAP_FRAME_ID
    if stamp is not None:
        msg.header.stamp = stamp
    msg.info.resolution = float(grid.resolution_m)
    msg.info.width = grid.width
    msg.info.height = grid.height
    msg.info.origin.position.x = float(grid.origin[0])
    msg.info.origin.position.y = float(grid.origin[1])
    msg.info.origin.orientation.w = 1.0
    cells = np.where(grid.occupied, GRID_OCCUPIED_VALUE, GRID_FREE_VALUE).astype(np.int8)
    msg.data = array.array("b", cells.tobytes())
    return msg


def grid_from_msg(msg: GridMsg) -> OccupancyGrid:
    """nav_msgs/OccupancyGrid -> our grid (``occupancy_grid.grid_of_map_message``, which bag readers
    use on the recorded messages too); raises ``ValueError`` for a malformed one."""
    return grid_of_map_message(msg)


def map_info_of(msg: GridMsg, sim_instance: str, house_id: str) -> messages.MapInfo:
    """The ``MapInfo`` announcing map message ``msg``: its digest is computed from the grid a receiver
    reads back (``grid_from_msg``), so sender and receiver hash the same values."""
    grid = grid_from_msg(msg)
    return messages.MapInfo(sim_instance=sim_instance, house_id=house_id, digest=grid_digest(grid),
                            width=grid.width, height=grid.height, resolution_m=grid.resolution_m)


def yaw_between(a: Point, b: Point) -> float:
    return math.atan2(b[1] - a[1], b[0] - a[0])


def pose_stamped(point: Point, yaw_rad: float = 0.0, stamp: Any = None) -> PoseStamped:
    msg = PoseStamped()
    msg.header.frame_id = MAP_FRAME_ID
    if stamp is not None:
        msg.header.stamp = stamp
    msg.pose.position.x = float(point[0])
    msg.pose.position.y = float(point[1])
    msg.pose.orientation.z = math.sin(yaw_rad / 2.0)
    msg.pose.orientation.w = math.cos(yaw_rad / 2.0)
    return msg


def path_msg(points: Sequence[Point], stamp: Any = None) -> PathMsg:
    msg = PathMsg()
    msg.header.frame_id = MAP_FRAME_ID
    if stamp is not None:
        msg.header.stamp = stamp
    poses = []
    for i, point in enumerate(points):
        yaw = yaw_between(point, points[i + 1]) if i + 1 < len(points) else 0.0
        poses.append(pose_stamped(point, yaw, stamp))
    msg.poses = poses
    return msg


# -- process main -------------------------------------------------------------------------------------


#: Signals that stop a node process; each first ends the episode the node serves (``stop_serving``).
STOP_SIGNALS = (signal.SIGINT, signal.SIGTERM)
#: Longest blocking wait of the node process's spin loop (s): how soon a stop signal is acted on.
STOP_POLL_S = 0.1


def run_node(node_factory: Callable[[], Node], args: Sequence[str] | None = None) -> int:
    """Init rclpy, build the node, spin until SIGINT/SIGTERM, clean up; return the exit code.

    A ``NodeConfigError`` raised while the node is built (bad parameters) is logged and gives
    ``EXIT_BAD_CONFIG``; a normal stop (Ctrl-C, SIGTERM) gives 0. Why the process handles the signals
    itself (rclpy's handlers off): rclpy's shut the context down at once, so a node could not end the
    episode it serves; here the signal only stops the spin loop, the node's ``stop_serving(<signal>)``
    (a ``ManagedNode``'s: cancel or fail its running episode, wait for the samples to be acknowledged)
    runs while the context still works, then the node is destroyed. A second signal stops at once.
    """
    memory = process_memory.configure_process()  # before rclpy starts: the rmw reads it at init
    rclpy.init(args=list(args) if args is not None else None, signal_handler_options=SignalHandlerOptions.NO)
    rclpy.logging.get_logger("prophec").debug("process memory: " + "; ".join(memory))
    stopped_by: list[str] = []

    def on_signal(signum: int, _frame: Any) -> None:
        stopped_by.append(signal.Signals(signum).name)
        signal.signal(signal.SIGINT, signal.default_int_handler)
        signal.signal(signal.SIGTERM, signal.SIG_DFL)

    previous = {sig: signal.signal(sig, on_signal) for sig in STOP_SIGNALS}
    node: Node | None = None
    code = 0
    try:
        node = node_factory()
        executor = SingleThreadedExecutor()
        executor.add_node(node)
        while rclpy.ok() and not stopped_by:
            executor.spin_once(timeout_sec=STOP_POLL_S)
        stop_serving = getattr(node, "stop_serving", None)
        if stopped_by and stop_serving is not None and rclpy.ok():
            stop_serving(stopped_by[0])
    except (KeyboardInterrupt, ExternalShutdownException):
        pass
    except rclpy_implementation.RCLError:
        # The context was shut down while the executor was building its wait set (rclpy 7.1.6
        # raises RCLError "context is not valid" then): a normal stop, not a fault.
        if rclpy.ok():
            raise
    except NodeConfigError as exc:
        rclpy.logging.get_logger("prophec").fatal(str(exc))
        code = EXIT_BAD_CONFIG
    finally:
        if node is not None:
            node.destroy_node()
        rclpy.try_shutdown()
        for sig, handler in previous.items():
            signal.signal(sig, handler)
    return code


def main_for(node_factory: Callable[[], Node]) -> None:
    """``main()`` body of a node module: ``sys.exit(run_node(factory, sys.argv))``."""
    sys.exit(run_node(node_factory, sys.argv))


# -- scene-graph tracking shared by the executor and planner -------------------------------------------


#: Payload bytes one backlog may hold (two maximal messages): messages for an episode whose request
#: has not arrived are kept, but a flood of valid foreign-episode snapshots must not grow a node
#: without bound (fuzzing found 40 foreign 1 MB snapshots took 250 MB before this bound).
BACKLOG_MAX_BYTES = 2 * messages.MAX_PAYLOAD_BYTES


class Backlog(typing.Generic[T]):
    """Messages kept until their episode starts: at most ``max_items`` and ``max_bytes`` of payload,
    the oldest dropped first (counted in ``dropped``)."""

    def __init__(self, max_items: int = EPISODE_HISTORY_DEPTH, max_bytes: int = BACKLOG_MAX_BYTES) -> None:
        self._items: deque[tuple[T, int]] = deque()
        self._bytes = 0
        self._max_items = max_items
        self._max_bytes = max_bytes
        self.dropped = 0

    def append(self, item: T, size_bytes: int) -> None:
        self._items.append((item, size_bytes))
        self._bytes += size_bytes
        while self._items and (len(self._items) > self._max_items or self._bytes > self._max_bytes):
            _, size = self._items.popleft()
            self._bytes -= size
            self.dropped += 1

    def take(self, wanted: Callable[[T], bool]) -> list[T]:
        """Remove and return the items ``wanted`` selects, oldest first."""
        taken = [item for item, _ in self._items if wanted(item)]
        kept = deque((item, size) for item, size in self._items if not wanted(item))
        self._items, self._bytes = kept, sum(size for _, size in kept)
        return taken

    def __len__(self) -> int:
        return len(self._items)

    @property
    def size_bytes(self) -> int:
        return self._bytes

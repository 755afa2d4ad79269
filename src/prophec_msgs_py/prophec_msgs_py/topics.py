"""Topic names and QoS descriptions of the prophec node suite, as plain data (no rclpy here).

Why plain data: the episode runner, bag tools and tests need the same names and QoS choices as the
nodes without importing rclpy; ``prophec_msgs_py.ros.adapter`` turns a ``QosSpec`` into an rclpy
profile.

Durability choices follow one rule: everything a late or restarted node needs to rebuild its state
is *latched* (reliable + TRANSIENT_LOCAL). Topics whose whole history matters (scene-graph deltas,
observations, arrivals, errors) keep a deep history; "current value" topics keep depth 1.
Commands (arrival, snapshot request) are latched too, so a message sent before discovery has
matched the receiver is still delivered when it does.

Reliability: every topic is reliable + latched except ``robot_pose`` (a volatile stream: only the
newest pose matters). Reliable delivery between live, matched endpoints needs no help from the
nodes; the nodes still recover from *lost* messages, because reliability is not end to end:
a subscriber or bridge configured best effort (a QoS override, a rosbridge/zenoh/DDS router, a
lossy relay such as ``prophec_sim.hardening.lossy_relay``), a Wi-Fi link that drops a
participant, or a writer that dies with its latched history (TRANSIENT_LOCAL samples are kept by
the writer only, so a killed sim takes its scene-graph and observation history with it). The
recovery mechanisms, all idempotent so duplicates are harmless:

- ``scene_graph``: ``seq`` names a version of the episode's observed graph (0 = initial graph, + 1
  per reached check; a snapshot carries the *current* version's seq), so a receiver detects a gap
  from the next delta, or from an observation's ``graph_seq`` when the last delta was lost, and
  asks for a snapshot on ``snapshot_request`` (again after a timeout while it still waits).
  Because seq numbers are a function of the checks, a restarted sim reproduces them exactly;
  receivers compare every version they already hold with the republished one.
- ``leaf_goal``: the planner re-sends the current goal while no observation answers it.
- ``arrival``: the executor re-sends an arrival while no observation answers it; a restarted
  executor re-publishes the arrivals of every observed decision, so the arrival history (which
  a restarted sim replays to rebuild its world) stays complete while an executor lives.
- ``observation``: the sim re-publishes the stored observation for a repeated arrival.
"""

from __future__ import annotations

from dataclasses import dataclass, replace
from enum import Enum

#: Prefix of every prophec topic. Relative (no leading ``/``): a node in namespace ``/robot1`` resolves
#: ``prophec/scene_graph`` to ``/robot1/prophec/scene_graph``, so ``--ros-args -r __ns:=/robot1`` moves
#: a whole suite and two robots share one domain without cross-talk. In the root namespace the
#: resolved names are ``/prophec/...`` (what bags record).
NAMESPACE = "prophec"

#: Prefix a lossy-link test moves the real publishers to (``prophec_sim.hardening.lossy_relay``
#: forwards ``RAW_NAMESPACE/<suffix>`` to ``NAMESPACE/<suffix>``, dropping a share of messages).
RAW_NAMESPACE = "prophec_raw"

#: The ROS root namespace.
ROOT_NAMESPACE = "/"

#: Frame of every pose, path, map and marker.
MAP_FRAME_ID = "map"

#: History depth of latched history topics: enough for a whole episode (decisions are bounded by
#: ``PlannerConfig.max_decisions`` = 200 by default, one delta and one observation per decision).
EPISODE_HISTORY_DEPTH = 1000
#: Reader (subscription) history depth of the scene graph in the nodes: what a reader may hold
#: before its node takes the samples. The writer keeps ``EPISODE_HISTORY_DEPTH`` for late joiners;
#: a reader keeps the newest 16 of a burst (a restarted node's replay), and a version it lost shows as
#: a gap that a snapshot request repairs. Why not deeper: snapshots are the one large message type
#: (up to ``MAX_SCENE_GRAPH_UPDATE_BYTES``), and DDS payload pools keep what a reader once held, so
#: depth x limit is memory a flood of valid snapshots can pin (16 x 4 MiB = 64 MiB). Observations and
#: arrivals keep the writer's depth: they are small, and a lost one cannot be asked for again.
SCENE_GRAPH_READER_DEPTH = 16
#: History depth of error reports kept for late subscribers.
ERROR_HISTORY_DEPTH = 100
#: Queue depth of streaming topics (poses): only the newest values matter.
STREAM_DEPTH = 10


class Reliability(str, Enum):
    RELIABLE = "reliable"
    BEST_EFFORT = "best_effort"


class Durability(str, Enum):
    VOLATILE = "volatile"
    TRANSIENT_LOCAL = "transient_local"


@dataclass(frozen=True)
class QosSpec:
    """A QoS profile as data (history is always KEEP_LAST ``depth``)."""

    depth: int
    reliability: Reliability = Reliability.RELIABLE
    durability: Durability = Durability.VOLATILE
    #: Automatic liveliness lease of the writer (s): readers learn within it that a writer died
    #: (also when it was killed); 0 = the DDS default (infinite).
    liveliness_lease_s: float = 0.0

    @property
    def latched(self) -> bool:
        return self.durability is Durability.TRANSIENT_LOCAL


#: Latched, whole-episode history: a restarted node replays snapshot + deltas / all observations.
LATCHED_HISTORY = QosSpec(EPISODE_HISTORY_DEPTH, Reliability.RELIABLE, Durability.TRANSIENT_LOCAL)
#: Latched current value.
LATCHED_LAST = QosSpec(1, Reliability.RELIABLE, Durability.TRANSIENT_LOCAL)
#: Requests a node's reader queues: requests sent back to back are each seen (and the older one
#: preempted with a status), not overwritten in a depth-1 queue before the node takes them.
REQUEST_READER_DEPTH = 16
#: Episode statuses kept by the planner's writer, so a client that starts waiting on any of the
#: last episodes (a preempted one included) still learns how it ended.
STATUS_HISTORY_DEPTH = 100
#: Latched recent statuses.
LATCHED_STATUSES = QosSpec(STATUS_HISTORY_DEPTH, Reliability.RELIABLE, Durability.TRANSIENT_LOCAL)
#: Latched short history of error reports.
LATCHED_ERRORS = QosSpec(ERROR_HISTORY_DEPTH, Reliability.RELIABLE, Durability.TRANSIENT_LOCAL)
#: Streaming values (robot pose while driving).
STREAM = QosSpec(STREAM_DEPTH, Reliability.RELIABLE, Durability.VOLATILE)


@dataclass(frozen=True)
class TopicSpec:
    """One topic: relative name (``prophec/<suffix>``), ROS message type (``pkg/msg/Type``), payload, QoS."""

    name: str
    ros_type: str
    qos: QosSpec
    payload: str = ""  # prophec_msgs_py.messages class carried as JSON in std_msgs/String, if any
    doc: str = ""
    reader_depth: int = 0  # history depth of the nodes' subscriptions; 0 = the writer's ``qos.depth``

    @property
    def reader_qos(self) -> QosSpec:
        """The QoS the nodes subscribe with (the writer's, with the reader's own history depth)."""
        return self.qos if not self.reader_depth else replace(self.qos, depth=self.reader_depth)

    def resolved(self, namespace: str = ROOT_NAMESPACE) -> str:
        """The full name under ``namespace`` (``/prophec/map`` in the root namespace)."""
        return resolve(self.name, namespace)


def validate_namespace(namespace: str) -> str:
    """``namespace`` in canonical form (``/robot1``, ``/`` for the root); ``ValueError`` naming the fault.

    The rules are ROS 2's: absolute, tokens of letters, digits and ``_`` not starting with a digit,
    no empty token, no trailing ``/`` (except the root). A relative ``robot1`` is taken as ``/robot1``.
    """
    if not isinstance(namespace, str):
        raise ValueError(f"namespace {namespace!r}: must be a string")
    text = namespace if namespace.startswith("/") else f"/{namespace}"
    if text == ROOT_NAMESPACE:
        return text
    for token in text[1:].split("/"):
        if not token or not (token[0].isalpha() or token[0] == "_") or not all(
            c.isascii() and (c.isalnum() or c == "_") for c in token
        ):
            raise ValueError(
                f"namespace {namespace!r}: token {token!r} is not a ROS name token "
                "(letters, digits, '_'; not empty; not starting with a digit)"
            )
    return text


def resolve(name: str, namespace: str = ROOT_NAMESPACE) -> str:
    """A relative topic name resolved under ``namespace`` the way rcl does; absolute names stay."""
    if name.startswith("/"):
        return name
    ns = validate_namespace(namespace)
    return f"/{name}" if ns == ROOT_NAMESPACE else f"{ns}/{name}"


def _topic(suffix: str) -> str:
    return f"{NAMESPACE}/{suffix}"


def suffix_of(topic: TopicSpec) -> str:
    """``scene_graph`` for ``prophec/scene_graph``."""
    return topic.name[len(NAMESPACE) + 1:]


def raw_name(topic: TopicSpec) -> str:
    """The topic's name under ``RAW_NAMESPACE`` (where a lossy-link test moves its publisher)."""
    return f"{RAW_NAMESPACE}/{suffix_of(topic)}"


STRING = "std_msgs/msg/String"

SCENE_GRAPH = TopicSpec(
    _topic("scene_graph"), STRING, LATCHED_HISTORY, "SceneGraphUpdate",
    "sim -> all: snapshot (seq 0) at episode start, then one delta per reached check (seq + 1 each); "
    "snapshots on request carry the current seq (seq = graph version)", SCENE_GRAPH_READER_DEPTH,
)
SNAPSHOT_REQUEST = TopicSpec(
    _topic("snapshot_request"), STRING, LATCHED_LAST, "SnapshotRequest",
    "receiver with a gap (or waiting for a version) -> sim: answer with a snapshot at the current seq",
)
MAP = TopicSpec(_topic("map"), "nav_msgs/msg/OccupancyGrid", LATCHED_LAST, "",
                "sim -> executor, planner: floor plan (a building's ground floor; every floor on floor_map_topic)")
#: Where one floor's plan of a multi-floor building goes: ``map/<floor_id>``.
FLOOR_MAP_PREFIX = "map/"


def floor_map_topic(floor_id: str) -> TopicSpec:
    """The latched map topic of one floor of a building, ``prophec/map/<floor_id>``.

    Why one topic per floor (each reliable, transient local, depth 1, like ``map``): a grid is a
    "current value" per floor, RViz's Map display shows one floor by picking its topic, a late
    subscriber gets every floor from the writers' histories, and ``map`` keeps carrying one grid
    (the ground floor), so floor-less tools and houses are unchanged. Which floors exist, and when a
    receiver has them all, the floors' ``MapInfo`` say (``MapFloor.index`` of ``count``).
    """
    return TopicSpec(_topic(f"{FLOOR_MAP_PREFIX}{floor_id}"), MAP.ros_type, LATCHED_LAST, "",
                     f"sim -> executor, planner: floor plan of floor {floor_id}")


#: Liveliness lease of a sim's MapInfo writer (s): how soon the others learn that a sim is gone, which
#: tells a restarted sim (the old one is gone) from a second sim on the domain (both alive).
SIM_LIVELINESS_LEASE_S = 1.0
#: MapInfos a writer keeps: a bridge whose map grows announces several in a row, a building one per
#: floor (at most ``messages.MAX_FLOORS`` = 16), and an announcement overwritten in a shallow queue
#: would leave its grid unannounced.
MAP_INFO_DEPTH = 16
MAP_INFO = TopicSpec(
    _topic("map_info"), STRING, QosSpec(MAP_INFO_DEPTH, Reliability.RELIABLE, Durability.TRANSIENT_LOCAL,
                                        SIM_LIVELINESS_LEASE_S), "MapInfo",
    "sim -> executor, planner: whose floor plan the map is (sim instance, house, grid digest)",
)
SEARCH_REQUEST = TopicSpec(
    _topic("search_request"), STRING, LATCHED_LAST, "SearchRequest", "user -> all: starts an episode",
    REQUEST_READER_DEPTH,
)
LEAF_GOAL = TopicSpec(
    _topic("leaf_goal"), STRING, LATCHED_LAST, "LeafGoal", "planner -> executor: the next container to check",
)
GOAL_POSE = TopicSpec(
    _topic("goal_pose"), "geometry_msgs/msg/PoseStamped", LATCHED_LAST, "", "planner: the goal's stand point",
)
GOAL_ACK = TopicSpec(
    _topic("goal_ack"), STRING, LATCHED_LAST, "GoalAck",
    "executor -> planner: a goal is being driven (path length, expected drive time)",
)
ARRIVAL = TopicSpec(
    _topic("arrival"), STRING, LATCHED_HISTORY, "Arrival",
    "executor -> sim: the robot reached (or could not reach) a goal; the sim then checks it",
)
OBSERVATION = TopicSpec(
    _topic("observation"), STRING, LATCHED_HISTORY, "Observation",
    "sim -> planner: outcome of one check (found, revealed ids, graph_seq of the delta)",
)
CANCEL_REQUEST = TopicSpec(
    _topic("cancel_request"), STRING, LATCHED_LAST, "CancelRequest",
    "user, or a node that cannot serve the episode -> all: stop an episode (the planner ends it as failed, "
    "the executor stops, the sim ignores it)",
)
EPISODE_STATUS = TopicSpec(
    _topic("episode_status"), STRING, LATCHED_STATUSES, "EpisodeStatus",
    "planner -> user: episode state (the last STATUS_HISTORY_DEPTH statuses stay latched)",
)
PATH = TopicSpec(_topic("path"), "nav_msgs/msg/Path", LATCHED_LAST, "", "executor: the A* path being driven")
ROBOT_POSE = TopicSpec(_topic("robot_pose"), "geometry_msgs/msg/PoseStamped", STREAM, "", "executor: robot pose")
ERRORS = TopicSpec(_topic("errors"), STRING, LATCHED_ERRORS, "ErrorReport", "any node: rejected input")
MARKERS_SCENE_GRAPH = TopicSpec(
    _topic("markers/scene_graph"), "visualization_msgs/msg/MarkerArray", LATCHED_LAST, "", "observed graph",
)
MARKERS_BELIEF = TopicSpec(
    _topic("markers/belief"), "visualization_msgs/msg/MarkerArray", LATCHED_LAST, "", "belief over leaves",
)

ALL_TOPICS: tuple[TopicSpec, ...] = (
    SCENE_GRAPH, SNAPSHOT_REQUEST, MAP, MAP_INFO, SEARCH_REQUEST, CANCEL_REQUEST, LEAF_GOAL, GOAL_POSE, GOAL_ACK,
    ARRIVAL, OBSERVATION, EPISODE_STATUS, PATH, ROBOT_POSE, ERRORS, MARKERS_SCENE_GRAPH, MARKERS_BELIEF,
)

#: Topics the user (a search client) publishes; the nodes only subscribe to them.
USER_TOPICS: tuple[TopicSpec, ...] = (SEARCH_REQUEST, CANCEL_REQUEST)

#: Node names (the parameter YAML files are keyed ``/**:``, so they apply under any name and namespace).
SIM_NODE = "household_sim"
EXECUTOR_NODE = "executor"
PLANNER_NODE = "planner"
#: Log line (start) with which the planner ends its start-up loads (``preload_priors``), whatever it
#: preloaded: its decisions queue behind them, so a launcher waits for this line (``prophec_sim.processes``).
PLANNER_READY_TEXT = "ready to decide"
DSG_BRIDGE_NODE = "dsg_bridge"


def topic_by_suffix(suffix: str) -> TopicSpec:
    """The ``TopicSpec`` named ``NAMESPACE/<suffix>``; ``KeyError`` naming the known suffixes otherwise."""
    for topic in ALL_TOPICS:
        if suffix_of(topic) == suffix:
            return topic
    raise KeyError(f"no prophec topic {suffix!r}; known: {sorted(suffix_of(t) for t in ALL_TOPICS)}")

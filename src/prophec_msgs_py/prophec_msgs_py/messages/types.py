"""Every message of the contract, one frozen dataclass each, registered under its schema name; each
class's ``_check`` holds its semantic checks (the codec derives the rest from the field types).
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from dataclasses import dataclass
from enum import Enum
from types import MappingProxyType
from typing import (
    Annotated,
    Any,
    Protocol,
)

from prophec_msgs_py.messages.codec import (
    Message,
    MessageError,
    _clip,
    _Fault,
    _register,
)
from prophec_msgs_py.messages.limits import (
    BELIEF_SUM_TOLERANCE,
    MAX_EDGES,
    MAX_EXCERPT_CHARS,
    MAX_ITEMS,
    MAX_NODES,
    MAX_STRING_LENGTH,
    Count,
    Id,
    Label,
    Length,
    MaybeId,
    Metres,
    Probability,
    Seconds,
    Seed,
    Text,
)
from prophec_msgs_py.scene_graph import (
    MAP_FRAME,
    Edge,
    Node,
    Point,
    SceneGraph,
    SceneGraphError,
)
from prophec_msgs_py.search import (
    EpisodeState,
    Method,
    PlannerConfig,
    Scenario,
)


#: Characters of a SHA-256 digest in hex (``MapInfo.digest``).
DIGEST_HEX_CHARS = 64


class UpdateKind(str, Enum):
    """A snapshot replaces the receiver's graph; a delta adds/updates nodes and adds edges."""

    SNAPSHOT = "snapshot"
    DELTA = "delta"


@_register("scene_graph_update")
@dataclass(frozen=True, kw_only=True)
class SceneGraphUpdate(Message):
    """The observed scene graph, whole (snapshot) or as a change (delta).

    ``seq`` increases by one per update of a publisher, so a receiver detects lost deltas and asks for
    a snapshot (``SnapshotRequest``). ``nodes`` are full node records (added or updated by id),
    ``edges`` are added. Deltas never remove anything: observations only add knowledge.
    """

    kind: UpdateKind
    seq: Count
    house_id: Id
    episode_id: MaybeId = ""
    frame_id: Id = MAP_FRAME
    #: The publishing sim process (``prophec_msgs_py.sim_identity``); None = not said (older recordings).
    sim_instance: Id | None = None
    nodes: Annotated[tuple[Node, ...], Length(0, MAX_NODES, "MAX_NODES")] = ()
    edges: Annotated[tuple[Edge, ...], Length(0, MAX_EDGES, "MAX_EDGES")] = ()

    def _check(self) -> None:
        if self.frame_id != MAP_FRAME:
            raise _Fault(f"{_clip(repr(self.frame_id))} is not {MAP_FRAME!r}", ".frame_id")
        first_at: dict[str, int] = {}
        for i, node in enumerate(self.nodes):
            if node.id in first_at:
                raise _Fault(f"duplicate node id {node.id!r} (first at nodes[{first_at[node.id]}])", f".nodes[{i}].id")
            first_at[node.id] = i
        edge_at: dict[tuple[str, str, Any], int] = {}
        snapshot = self.kind is UpdateKind.SNAPSHOT
        for i, edge in enumerate(self.edges):
            key = edge.key
            if key in edge_at:
                raise _Fault(f"duplicate edge (first at edges[{edge_at[key]}])", f".edges[{i}]")
            edge_at[key] = i
            if snapshot and (edge.source not in first_at or edge.target not in first_at):
                end = "source" if edge.source not in first_at else "target"
                node_id = getattr(edge, end)
                raise _Fault(f"unknown node {node_id!r} (a snapshot's edges join its own nodes)", f".edges[{i}].{end}")
        if snapshot:
            try:
                SceneGraph(self.nodes, self.edges)
            except SceneGraphError as exc:
                raise _Fault(str(exc)) from None

    def to_graph(self) -> SceneGraph:
        """The graph a snapshot describes (a delta needs a base: ``apply_update``)."""
        if self.kind is not UpdateKind.SNAPSHOT:
            raise MessageError(f"{self.NAME}.kind", "only a snapshot converts to a graph on its own")
        try:
            return SceneGraph(self.nodes, self.edges)
        except SceneGraphError as exc:
            raise MessageError(self.NAME, str(exc)) from None

    def summary(self) -> str:
        return (
            f"{self.kind.value} seq={self.seq} house={self.house_id} episode={self.episode_id or '-'}: "
            f"{len(self.nodes)} nodes, {len(self.edges)} edges"
        )


@_register("search_request")
@dataclass(frozen=True, kw_only=True)
class SearchRequest(Message):
    """Start an episode: find an object of type ``target`` with ``method`` in ``scenario``.

    ``start_room`` None lets the simulator choose (seeded); ``planner`` travels whole so the
    planner node, the episode runner and bag replays use identical parameters.
    """

    episode_id: Id
    target: Label
    method: Method
    scenario: Scenario
    start_room: Id | None = None
    planner: PlannerConfig = PlannerConfig()

    def summary(self) -> str:
        return (
            f"episode={self.episode_id} target={self.target!r} method={self.method.value} "
            f"scenario={self.scenario.value} start_room={self.start_room or '-'} seed={self.planner.seed}"
        )


class DecisionLike(Protocol):
    """What ``LeafGoal.from_decision`` reads (``prophec_planner.planner.Decision`` fits)."""

    leaf: str
    method: Method
    belief: Mapping[str, float]
    first_actions: tuple[str, ...]
    best_values: tuple[float, ...]
    planning_time_s: float
    seed: int
    map_digest: str | None


@_register("leaf_goal")
@dataclass(frozen=True, kw_only=True)
class LeafGoal(Message):
    """The planner's decision: go check container ``node_id``, standing at ``position`` (metres, map).

    The evidence fields record why (belief over the candidate leaves, PROPHE-C's first action and best
    value per hallucinated graph, the decision's seed) so a bag replays and audits every decision.
    """

    episode_id: Id
    decision_index: Count
    node_id: Id
    position: Point
    method: Method
    belief: Annotated[Mapping[Id, Probability], Length(0, MAX_ITEMS, "MAX_ITEMS")]
    first_actions: tuple[Id, ...] = ()
    best_values: tuple[float, ...] = ()
    planning_time_s: Seconds = 0.0
    seed: Seed = 0
    #: ``PlannerMaps.digest`` of the floor plans the decision used (None, or omitted on the wire: no map).
    map_digest: Annotated[str, Length(DIGEST_HEX_CHARS, DIGEST_HEX_CHARS, "DIGEST_HEX_CHARS")] | None = None

    def _check(self) -> None:
        if self.map_digest is not None and any(c not in "0123456789abcdef" for c in self.map_digest):
            raise _Fault("must be a lower-case hex SHA-256 digest", ".map_digest")
        if self.belief:
            total = math.fsum(self.belief.values())
            if abs(total - 1.0) > BELIEF_SUM_TOLERANCE:
                raise _Fault(f"probabilities sum to {total!r}, not 1 (tolerance {BELIEF_SUM_TOLERANCE})", ".belief")
            if self.node_id not in self.belief:
                raise _Fault(f"{self.node_id!r} is not among the belief's leaves", ".node_id")
        if len(self.first_actions) != len(self.best_values):
            raise _Fault(
                f"{len(self.best_values)} values for {len(self.first_actions)} first actions (one per hallucination)",
                ".best_values",
            )

    @classmethod
    def from_decision(
        cls, decision: DecisionLike, *, episode_id: str, decision_index: int, position: Point
    ) -> LeafGoal:
        """Wrap a planner decision; ``position`` is the leaf's stand point (``Node.stand_point``)."""
        return cls(
            episode_id=episode_id,
            decision_index=decision_index,
            node_id=decision.leaf,
            position=(float(position[0]), float(position[1])),
            method=decision.method,
            belief=MappingProxyType({k: float(v) for k, v in decision.belief.items()}),
            first_actions=tuple(decision.first_actions),
            best_values=tuple(float(v) for v in decision.best_values),
            planning_time_s=float(decision.planning_time_s),
            seed=int(decision.seed),
            map_digest=decision.map_digest,
        )

    def summary(self) -> str:
        p = self.belief.get(self.node_id)
        belief = f" p={p:.3f}" if p is not None else ""
        return (
            f"episode={self.episode_id} #{self.decision_index} -> {self.node_id} at "
            f"({self.position[0]:.2f}, {self.position[1]:.2f}) [{self.method.value}{belief}, "
            f"{self.planning_time_s * 1e3:.1f} ms]"
        )


@_register("goal_ack")
@dataclass(frozen=True, kw_only=True)
class GoalAck(Message):
    """Executor -> planner: goal ``decision_index`` is being driven (``path_length_m`` metres, about
    ``expected_s`` seconds at the current speed; 0 = arrives at once).

    Why: the planner re-sends a goal only on evidence of loss, i.e. no acknowledgement, or no
    observation long after the expected drive time, never just because a drive is long.
    """

    episode_id: Id
    decision_index: Count
    node_id: Id
    path_length_m: Metres = 0.0
    expected_s: Seconds = 0.0

    def summary(self) -> str:
        return (f"episode={self.episode_id} #{self.decision_index} {self.node_id}: driving {self.path_length_m:.2f} m, "
                f"about {self.expected_s:.1f} s")


@_register("arrival")
@dataclass(frozen=True, kw_only=True)
class Arrival(Message):
    """Executor -> simulator: the robot reached the stand point of goal ``node_id`` (or could not).

    ``path_length_m`` is the distance driven for this goal (finite; 0 when nothing was driven);
    ``reason`` says why when ``reached`` is false. The simulator answers with an ``Observation``.
    """

    episode_id: Id
    decision_index: Count
    node_id: Id
    path_length_m: Metres = 0.0
    reached: bool = True
    reason: Text = ""

    def _check(self) -> None:
        if not self.reached and not self.reason:
            raise _Fault("must say why the goal was not reached", ".reason")

    def summary(self) -> str:
        outcome = "reached" if self.reached else f"NOT reached ({self.reason})"
        return f"episode={self.episode_id} #{self.decision_index} {self.node_id} {outcome} after {self.path_length_m:.2f} m"


@_register("observation")
@dataclass(frozen=True, kw_only=True)
class Observation(Message):
    """What happened at a leaf goal: reached or not, found or not, which nodes it revealed.

    ``node_reached`` is the goal's node id. ``reached`` is false when the goal was unreachable
    (``reason`` says why; nothing is observed then, so ``found`` is false). ``path_length_m`` is the
    distance travelled for this goal. ``graph_seq`` is the ``seq`` of the scene-graph update that
    carries this check's reveal (for an unreached goal: the publisher's current seq), so a receiver
    waits until its graph includes it before planning the next decision.
    """

    episode_id: Id
    decision_index: Count
    node_reached: Id
    found: bool
    revealed_node_ids: tuple[Id, ...] = ()
    path_length_m: Metres = 0.0
    reached: bool = True
    reason: Text = ""
    graph_seq: Count = 0
    #: The sim process and house that checked (``prophec_msgs_py.sim_identity``); None = not said.
    sim_instance: Id | None = None
    house_id: Id | None = None

    def _check(self) -> None:
        if not self.reached:
            if self.found:
                raise _Fault("an unreached goal cannot have found the target", ".found")
            if not self.reason:
                raise _Fault("must say why the goal was not reached", ".reason")

    def summary(self) -> str:
        outcome = ("FOUND" if self.found else "not found") if self.reached else f"UNREACHED ({self.reason})"
        return (
            f"episode={self.episode_id} #{self.decision_index} at {self.node_reached}: {outcome}, "
            f"{len(self.revealed_node_ids)} revealed, {self.path_length_m:.2f} m, graph seq {self.graph_seq}"
        )


@_register("episode_status")
@dataclass(frozen=True, kw_only=True)
class EpisodeStatus(Message):
    """Episode state machine updates; ``found_at`` is set exactly when ``state`` is found.

    ``stamp_s`` (optional) is the publisher's clock in seconds.
    """

    episode_id: Id
    state: EpisodeState
    reason: Text = ""
    decisions: Count = 0
    found_at: Id | None = None
    stamp_s: Seconds | None = None

    def _check(self) -> None:
        if self.state is EpisodeState.FOUND and self.found_at is None:
            raise _Fault("state found needs the node id where the target was found", ".found_at")
        if self.state is not EpisodeState.FOUND and self.found_at is not None:
            raise _Fault(f"must be null unless state is found (state is {self.state.value})", ".found_at")

    def summary(self) -> str:
        where = f" at {self.found_at}" if self.found_at else ""
        why = f" ({self.reason})" if self.reason else ""
        return f"episode={self.episode_id} {self.state.value}{where} after {self.decisions} decisions{why}"


#: Most floors a building's maps may announce (the generator builds 1-5; a ``MapFloor`` says how many).
MAX_FLOORS = 16
#: Most nodes and edges one floor's travel skeleton may carry (its floor, stairs and lift rooms, links).
MAX_SKELETON_ITEMS = 256


@dataclass(frozen=True, kw_only=True)
class MapFloor:
    """Which floor of a building a ``MapInfo``'s grid is, and that floor's travel skeleton.

    ``index`` (0 = the ground floor) of ``count`` floors lets a receiver know when it holds every
    floor. The skeleton is ground truth about the building's structure, like the grid itself: the
    building and floor nodes, this floor's stairs and lift rooms (``nodes``) and the containment and
    ``stairs``/``lift`` edges that touch them (``edges``), so an executor routes across floors exactly
    as the episode runner does on the ground truth, whatever part of the building the robot has seen.
    """

    floor_id: Id
    index: Count
    count: Count
    nodes: Annotated[tuple[Node, ...], Length(0, MAX_SKELETON_ITEMS, "MAX_SKELETON_ITEMS")] = ()
    edges: Annotated[tuple[Edge, ...], Length(0, MAX_SKELETON_ITEMS, "MAX_SKELETON_ITEMS")] = ()


@_register("map_info")
@dataclass(frozen=True, kw_only=True)
class MapInfo(Message):
    """The identity of the floor plan a sim publishes on the map topic (latched beside it).

    ``nav_msgs/OccupancyGrid`` carries only a frame id, so this companion names the sim instance,
    its house and the grid's SHA-256 ``digest`` (``sim_identity.grid_digest``); an executor drives
    only on a grid whose digest the episode's sim instance announced. In a multi-floor building
    there is one per floor, ``floor`` saying which (None, or omitted on the wire: a floor-less house,
    whose one grid is on the map topic; older recordings decode unchanged).
    """

    sim_instance: Id
    house_id: Id
    digest: Annotated[str, Length(DIGEST_HEX_CHARS, DIGEST_HEX_CHARS, "DIGEST_HEX_CHARS")]
    width: Count
    height: Count
    resolution_m: Metres
    frame_id: Id = MAP_FRAME
    floor: MapFloor | None = None

    def _check(self) -> None:
        if any(c not in "0123456789abcdef" for c in self.digest):
            raise _Fault("must be a lower-case hex SHA-256 digest", ".digest")
        floor = self.floor
        if floor is None:
            return
        if not 1 <= floor.count <= MAX_FLOORS:
            raise _Fault(f"{floor.count} floors: a building has 1..{MAX_FLOORS}", ".floor.count")
        if floor.index >= floor.count:
            raise _Fault(f"index {floor.index} of {floor.count} floors (0-based)", ".floor.index")
        if not all(c.isascii() and (c.isalnum() or c == "_") for c in floor.floor_id) or floor.floor_id[0].isdigit():
            raise _Fault(f"{_clip(repr(floor.floor_id))} is not a ROS topic name token ([A-Za-z_][A-Za-z0-9_]*): "
                         "it names the floor's map topic", ".floor.floor_id")
        if floor.floor_id not in {n.id for n in floor.nodes}:
            raise _Fault(f"the skeleton lacks the floor node {floor.floor_id!r}", ".floor.nodes")

    def summary(self) -> str:
        where = "" if self.floor is None else f" floor {self.floor.floor_id} ({self.floor.index + 1}/{self.floor.count})"
        return (f"map of house {self.house_id}{where} from sim instance {self.sim_instance}: {self.width} x "
                f"{self.height} cells of {self.resolution_m:g} m, digest {self.digest[:12]}")


@_register("error_report")
@dataclass(frozen=True, kw_only=True)
class ErrorReport(Message):
    """A node rejected input on ``topic``: published on the diagnostics topic, bounded in size."""

    node: Id
    topic: Id
    reason: Text
    excerpt: Annotated[str, Length(0, MAX_EXCERPT_CHARS, "MAX_EXCERPT_CHARS")] = ""

    @classmethod
    def about(cls, node: str, topic: str, error: BaseException | str, payload: str | bytes = "") -> ErrorReport:
        """Build a report from a rejected payload, cutting reason and excerpt to their limits."""
        if isinstance(payload, (bytes, bytearray)):
            # 4 bytes per character at most in UTF-8: enough bytes for a full-length excerpt.
            payload = bytes(payload[: 4 * MAX_EXCERPT_CHARS]).decode("utf-8", errors="replace")
        return cls(node=node, topic=topic, reason=_cut(str(error), MAX_STRING_LENGTH), excerpt=_cut(payload, MAX_EXCERPT_CHARS))

    def summary(self) -> str:
        return f"{self.node} rejected input on {self.topic}: {_clip(self.reason)}"


def _cut(text: str, limit: int) -> str:
    """``text`` shortened to ``limit`` characters, made safe to encode (lone surrogates replaced)."""
    text = text[:limit]
    return text.encode("utf-8", errors="replace").decode("utf-8")


@_register("snapshot_request")
@dataclass(frozen=True, kw_only=True)
class SnapshotRequest(Message):
    """A receiver that detected a sequence gap (or just started) asks the simulator for a snapshot."""

    requester: Id
    reason: Text = ""

    def summary(self) -> str:
        return f"from {self.requester}: {self.reason or '-'}"


@_register("cancel_request")
@dataclass(frozen=True, kw_only=True)
class CancelRequest(Message):
    """Stop episode ``episode_id`` (the search client sends it on Ctrl-C; the sim, planner or executor
    sends it, as ``requester``, for an episode it cannot serve: a refused request, a floor plan that
    never came, the node deactivated or stopped mid-episode).

    Every node honours it: the planner ends the episode as failed with a reason naming the
    requester, the executor stops driving and drops the episode's goals, the sim ignores the
    episode's later arrivals. Cancelling an episode that already ended, or an unknown one, is a no-op.
    """

    episode_id: Id
    requester: Id
    reason: Text = ""

    def summary(self) -> str:
        return f"cancel episode={self.episode_id} by {self.requester}: {self.reason or '-'}"

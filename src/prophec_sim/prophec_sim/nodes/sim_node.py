"""Household sim node: the world's single source of truth over ROS.

It holds the ground-truth house and, per episode, a ``World``. It publishes the floor plan
(latched), a scene-graph snapshot when a search request starts an episode, then one delta per
check. It is also the authority on observations: the executor only reports an ``Arrival``
(reached or not, distance driven); the sim checks the container with ``World.check`` and publishes
the ``Observation`` (found, revealed ids, ``graph_seq`` of the delta that carries the reveal).
Why here: only the sim knows the ground truth, so "found" is never computed from a partial copy.

Buildings (``building`` parameter: a preset of ``world.building_generator``, seeded by
``building_seed``): every floor's grid goes out latched on its own topic ``map/<floor_id>``
(``topics.floor_map_topic``: one Map display per floor in RViz), each announced first by a MapInfo
whose ``floor`` names the floor, its index of the floor count and its stairs/lift skeleton
(``prophec_msgs_py.floor_maps``); ``map`` carries the ground floor, announced by the ground floor's
MapInfo (same digest). A floor-less house publishes one grid on ``map`` and one
MapInfo without a floor.

Identity: the sim names its process (``sim_instance``, fresh per start) and its house in every
scene-graph update and observation, and announces its floor plan with a latched ``MapInfo`` (instance,
house, grid digest; ``prophec_msgs_py.sim_identity``), so receivers reject maps and graphs that are not
their episode's. Requests: an id runs once; a new id while an episode runs (not ended on the planner's
status topic) preempts it, and without a start room the new episode starts in the room of the robot's
last reached container (so does a request after a cancelled episode). A request the sim cannot run (a
scenario it does not serve, a start room that is not a room of its house, a target the world refuses)
is reported and cancelled in the sim's name, so the planner fails it at once with the sim's reason;
deactivating or stopping the sim mid-episode cancels the episode naming the transition or signal.

Arrivals are checked only where a planner goal sends the robot (``nodes.arrival_gate``): the sim
follows the goals, and an arrival at another leaf than its decision's goal is reported and checks
nothing (a forged one would otherwise use up the decision); one that comes before its goal waits for it.

Repeated arrivals for an already checked decision (a restarted executor re-driving a latched goal,
an executor re-sending an unanswered arrival over a lossy link) are idempotent: the stored
observation is re-published and nothing is re-checked.

Recovery after a kill. The sim's latched scene-graph and observation history dies with it (a
TRANSIENT_LOCAL history is kept by its writer), but the request (the user's writer) and every
arrival of the episode (the executor's writer, complete because a restarted executor re-publishes
the arrivals of all observed decisions) survive. A restarted sim with the same house parameters
therefore rebuilds the ``World`` by replaying the arrivals in decision order through the normal
path, i.e. ``World.check`` in observation order, and republishes exactly the stream that died:
snapshot seq 0, one delta per reached check, the same observations with the same ``graph_seq``
(seq numbers are graph versions, a function of the checks; snapshots answering a
``SnapshotRequest`` carry the current seq and never consume one). Arrivals that come before their
request (latched topics arrive in no particular order) or ahead of the next expected decision are
buffered, not rejected. Verification: each replayed check must be legal in the rebuilt world
(a known, unexplored container at that point), else the sim refuses it with an ``ErrorReport`` and
checks nothing; every receiver compares each republished version with the one it held
(``GraphTracker``), and the planner, which owns the episode status, fails the episode with that
reason when they differ (e.g. a sim restarted with another house seed).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field, replace
from pathlib import Path
from typing import Any

from std_msgs.msg import String

from prophec_msgs_py import messages, topics
from prophec_msgs_py.episode_ids import DEFAULT_MAX_CLOCK_SKEW_S, MAX_CLOCK_SKEW_LIMIT_S, RequestLedger
from prophec_msgs_py.floor_maps import map_floors
from prophec_msgs_py.sim_identity import new_instance_id
from prophec_msgs_py.house import House
from prophec_msgs_py.ros.managed_node import ManagedNode
from prophec_msgs_py.ros.adapter import (
    Backlog,
    CancelWatch,
    EpisodeEnds,
    ErrorReporter,
    NodeConfigError,
    declare_config,
    grid_to_msg,
    main_for,
    map_info_of,
    make_publisher,
    make_subscription,
    string_msg,
)
from prophec_msgs_py.ros.request_intake import new_request
from prophec_msgs_py.search import Scenario
from prophec_msgs_py.topics import EPISODE_HISTORY_DEPTH
from prophec_sim.nodes.arrival_gate import GoalBook, Verdict, keep_waiting
from prophec_sim.world.generator import DEFAULT_HOUSE_SEED
from prophec_sim.world.household import World, WorldError


@dataclass(frozen=True)
class SimConfig:
    """Parameters of the household sim node."""

    # Read-only (no "runtime" key): the house and scenario define the world of every episode.
    house_seed: int = field(default=DEFAULT_HOUSE_SEED, metadata={
        "description": "seed of the generated house (dataset_file empty)", "range": (0, messages.INT64_MAX)})
    dataset_file: str = field(default="", metadata={"description": "data-set house JSON file; '' = generated house"})
    scenario: str = field(
        default="",
        metadata={"description": "'' = the request's scenario; else fully_known|partially_observed, and requests "
                                 "for the other scenario are rejected"},
    )
    start_room: str = field(
        default="", metadata={"description": "start room id when the request names none; '' = the first room"}
    )
    building: str = field(default="", metadata={
        "description": "multi-floor building preset (home, office36, office100, office200); '' = a house "
                       "(dataset_file or house_seed)"})
    building_seed: int = field(default=0, metadata={
        "description": "seed of the generated building (building set)", "range": (0, messages.INT64_MAX)})
    max_clock_skew_s: float = field(default=DEFAULT_MAX_CLOCK_SKEW_S, metadata={
        "description": "seconds a search request's source timestamp may be ahead of this node's clock; a "
                       "request stamped further ahead is rejected and reported (it would supersede every "
                       "later request)", "range": (0.0, MAX_CLOCK_SKEW_LIMIT_S)})

    def validate(self) -> SimConfig:
        if self.house_seed < 0:
            raise ValueError(f"house_seed: {self.house_seed} must be >= 0")
        if not (math.isfinite(self.max_clock_skew_s) and self.max_clock_skew_s > 0):
            raise ValueError(f"max_clock_skew_s: {self.max_clock_skew_s} must be a finite number > 0")
        if self.building_seed < 0:
            raise ValueError(f"building_seed: {self.building_seed} must be >= 0")
        if self.building:
            from prophec_sim.world.building_generator import PRESETS

            if self.building not in PRESETS:
                raise ValueError(f"building: {self.building!r} is not one of {sorted(PRESETS)} (or '')")
            if self.dataset_file:
                raise ValueError("building and dataset_file are exclusive: set one")
        valid = {s.value for s in Scenario}
        if self.scenario and self.scenario not in valid:
            raise ValueError(f"scenario: {self.scenario!r} is not one of {sorted(valid)} (or '')")
        if self.dataset_file and not Path(self.dataset_file).is_file():
            raise ValueError(f"dataset_file: {self.dataset_file!r} is not a readable file")
        return self


def load_house(config: SimConfig) -> House:
    """The configured house; any loader fault becomes a ``NodeConfigError`` naming the source."""
    try:
        if config.building:
            from prophec_sim.world.building_generator import generate_preset

            return generate_preset(config.building, config.building_seed)
        if config.dataset_file:
            from prophec_msgs_py.dataset import load_house as load_dataset_house

            return load_dataset_house(Path(config.dataset_file))
        from prophec_sim.world.generator import generate_house

        return generate_house(config.house_seed)
    except (ValueError, OSError) as exc:
        source = (f"building {config.building} seed {config.building_seed}" if config.building else
                  config.dataset_file or f"generator seed {config.house_seed}")
        raise NodeConfigError(f"cannot load the house from {source}: {exc}") from exc


@dataclass
class _Episode:
    request: messages.SearchRequest
    world: World
    start_room: str
    seq: int = -1  # version of the observed graph: 0 = the initial snapshot, + 1 per reached check
    observations: dict[int, messages.Observation] = field(default_factory=dict)
    #: Arrivals ahead of the next expected decision (a lossy link delivered a later one first).
    ahead: dict[int, tuple[messages.Arrival, str]] = field(default_factory=dict)
    #: Arrivals of the next decision waiting for its goal (``arrival_gate``).
    before_goal: list[tuple[messages.Arrival, str]] = field(default_factory=list)


class SimNode(ManagedNode):
    def __init__(self) -> None:
        super().__init__(topics.SIM_NODE)

    def configure(self) -> None:
        """Parameters, resources, publishers, subscriptions and timers (lifecycle ``configure``)."""
        self.config: SimConfig = declare_config(self, SimConfig)
        self.house = load_house(self.config)
        rooms = self.house.rooms()
        if not rooms:
            raise NodeConfigError(f"house {self.house.id} has no rooms")
        if self.config.start_room and self.config.start_room not in rooms:
            raise NodeConfigError(
                f"start_room: {self.config.start_room!r} is not a room of house {self.house.id} (rooms: {rooms})"
            )
        self.errors = ErrorReporter(self, topics.ERRORS)
        self.graph_pub = make_publisher(self, topics.SCENE_GRAPH)
        self.observation_pub = make_publisher(self, topics.OBSERVATION)
        self.map_pub = make_publisher(self, topics.MAP)
        self.floors = map_floors(self.house)
        self.floor_pubs = {f.floor_id: make_publisher(self, topics.floor_map_topic(f.floor_id)) for f in self.floors}
        make_subscription(self, topics.SEARCH_REQUEST, self._on_request)
        make_subscription(self, topics.ARRIVAL, self._on_arrival)
        make_subscription(self, topics.SNAPSHOT_REQUEST, self._on_snapshot_request)
        #: The planner's goals: where an arrival may be checked.
        self.goals = GoalBook()
        make_subscription(self, topics.LEAF_GOAL, self._on_goal)
        self.cancels = CancelWatch(self, self.errors)
        self.ends = EpisodeEnds(self, self.errors)
        self.ledger = RequestLedger()
        self.episode: _Episode | None = None
        #: Arrivals received before their episode's request (a restarted sim's latched history).
        self.early_arrivals: Backlog[tuple[messages.Arrival, str]] = Backlog()
        self._foreign_reported: set[str] = set()
        #: This process's identity in every message it sends (a second sim, a restart: another instance).
        self.instance = new_instance_id(self.house.id)
        self.map_info_pub = make_publisher(self, topics.MAP_INFO)
        self.get_logger().info(
            f"house {self.house.id} ({self.house.source}), sim instance {self.instance}: {len(rooms)} rooms, "
            f"{len(self.house.graph)} nodes; waiting for a search request on {topics.SEARCH_REQUEST.name}"
        )

    def on_activated(self) -> None:
        """The floor plan goes out once the node is active (latched: late subscribers get it),
        announced first by its MapInfo (this instance, the house, the grid's digest)."""
        stamp = self.get_clock().now().to_msg()
        if not self.floors:
            grid_msg = grid_to_msg(self.house.grid, stamp)
            self.map_info_pub.publish(string_msg(map_info_of(grid_msg, self.instance, self.house.id)))
            self.map_pub.publish(grid_msg)
            return
        for floor in self.floors:  # bottom to top: the ground floor's info also announces ``map``
            grid_msg = grid_to_msg(self.house.floor_grids[floor.floor_id], stamp)
            info = replace(map_info_of(grid_msg, self.instance, self.house.id), floor=floor)
            self.map_info_pub.publish(string_msg(info))
            self.floor_pubs[floor.floor_id].publish(grid_msg)
            if floor.index == 0:
                self.map_pub.publish(grid_msg)
        self.get_logger().info(f"published {len(self.floors)} floor plans on "
                               f"{', '.join(topics.floor_map_topic(f.floor_id).name for f in self.floors)}")

    # -- episode start ----------------------------------------------------------------------------

    def _on_request(self, msg: String, msg_info: Any) -> None:
        """A search request; ``msg_info`` (rclpy's MessageInfo) carries its source timestamp, which
        orders it against the other requests (``RequestLedger``: the newest-issued one wins)."""
        judged = new_request(self, self.errors, self.ledger, msg.data, msg_info, self.config.max_clock_skew_s)
        if judged is None:
            return
        request, order = judged
        if self.config.scenario and request.scenario.value != self.config.scenario:
            self._refuse(request, f"request {request.episode_id!r} asks for scenario {request.scenario.value}, "
                                  f"this sim serves {self.config.scenario}", msg.data)
            return
        start_room = request.start_room or self._robot_room() or self.config.start_room or self.house.rooms()[0]
        if start_room not in self.house.rooms():
            self._refuse(request, f"request {request.episode_id!r}: start_room {start_room!r} is not a room of "
                                  f"house {self.house.id}", msg.data)
            return
        try:
            world = World(self.house, request.scenario, start_room, request.target)
        except (WorldError, ValueError) as exc:
            self._refuse(request, f"request {request.episode_id!r}: {exc}", msg.data)
            return
        self.ledger.accept(request, order)
        self.episode = _Episode(request, world, start_room, seq=0)
        self._publish_snapshot("episode start")
        self.get_logger().info(
            f"episode {request.episode_id}: find {request.target!r} ({request.scenario.value}, "
            f"{request.method.value}) from {start_room}"
        )
        recorded_by_index: dict[int, tuple[messages.Arrival, str]] = {}
        # First per decision: later ones are re-sends of the same arrival.
        for item in self.early_arrivals.take(lambda item: item[0].episode_id == request.episode_id):
            recorded_by_index.setdefault(item[0].decision_index, item)
        recorded = [recorded_by_index[i] for i in sorted(recorded_by_index)]
        if recorded:
            self.get_logger().warning(
                f"episode {request.episode_id}: rebuilding the world from {len(recorded)} recorded arrivals "
                "(restarted mid-episode)"
            )
        for arrival, text in recorded:
            self._handle_arrival(arrival, text)

    def _refuse(self, request: messages.SearchRequest, reason: str, text: str) -> None:
        """A request this sim cannot run: reported, and cancelled in the sim's name, so the planner ends
        the episode FAILED with this reason at once (it would otherwise wait for a scene graph that
        never comes, ``first_graph_timeout_s``). The sim's current episode, if any, is untouched."""
        self.errors.report(topics.SEARCH_REQUEST.name, reason, text)
        self.cancels.send(request.episode_id, f"{topics.SIM_NODE} refused the request: {reason}")

    def end_running_episode(self, why: str) -> bool:
        """The sim stops serving (deactivate, shutdown, a stop signal): its running episode is cancelled
        in its name (the planner ends it FAILED with ``why``)."""
        episode = self.episode
        if episode is None:
            return False
        episode_id = episode.request.episode_id
        if self.ends.ended(episode_id) or self.cancels.cancelled(episode_id) is not None or any(
                o.found for o in episode.observations.values()):
            return False
        self.cancels.send(episode_id, f"{why} during the episode: the sim stopped serving it")
        return True

    def _robot_room(self) -> str | None:
        """When a request follows an episode that was preempted or cancelled (the robot stopped where it
        was): the room of the robot's last reached container (or that episode's start room), so the new
        episode starts where the robot is. None after an episode that ended otherwise (the new one
        starts at its start room, as the episode runner does)."""
        episode = self.episode
        if episode is None or any(o.found for o in episode.observations.values()):
            return None
        episode_id = episode.request.episode_id
        if self.ends.ended(episode_id) and self.cancels.cancelled(episode_id) is None:
            return None
        reached = [o.node_reached for _, o in sorted(episode.observations.items()) if o.reached]
        room = self.house.graph.room_of(reached[-1]) if reached else None
        return room or episode.start_room

    def _publish_snapshot(self, why: str) -> None:
        """A snapshot of the current version (same seq as the update that made it: seq = graph version)."""
        episode = self.episode
        assert episode is not None
        update = messages.snapshot_of(
            episode.world.observed, episode.seq, self.house.id, episode_id=episode.request.episode_id,
            sim_instance=self.instance,
        )
        self.graph_pub.publish(string_msg(update))
        self.get_logger().info(f"snapshot seq {episode.seq} ({why}): {len(episode.world.observed)} nodes")

    def _on_snapshot_request(self, msg: String) -> None:
        request = self.errors.decode(topics.SNAPSHOT_REQUEST.name, msg.data, messages.SnapshotRequest)
        if request is None or self.episode is None:
            return
        self._publish_snapshot(f"asked by {request.requester}: {request.reason}")

    # -- checks --------------------------------------------------------------------------------------

    def _on_arrival(self, msg: String) -> None:
        arrival = self.errors.decode(topics.ARRIVAL.name, msg.data, messages.Arrival)
        if arrival is None:
            return
        if self.cancels.cancelled(arrival.episode_id) is not None:
            self.get_logger().info(f"arrival {arrival.decision_index} of cancelled episode {arrival.episode_id} ignored")
            return
        episode = self.episode
        if episode is None or arrival.episode_id != episode.request.episode_id:
            # Kept (bounded): after a restart the executor's latched arrivals may precede the request.
            self.early_arrivals.append((arrival, msg.data), len(msg.data))
            if episode is not None and arrival.episode_id not in self._foreign_reported:
                # Once per foreign episode: a restarted sim sees the whole latched history of older episodes.
                self._foreign_reported.add(arrival.episode_id)
                self.errors.report(
                    topics.ARRIVAL.name,
                    f"arrival for episode {arrival.episode_id!r}, current episode is {episode.request.episode_id!r}",
                    msg.data,
                )
            return
        self._handle_arrival(arrival, msg.data)

    def _handle_arrival(self, arrival: messages.Arrival, text: str) -> None:
        """Check (or answer again) one arrival of the current episode, then any buffered later ones."""
        episode = self.episode
        assert episode is not None
        known = episode.observations.get(arrival.decision_index)
        if known is not None:
            if known.node_reached != arrival.node_id:
                self.errors.report(
                    topics.ARRIVAL.name,
                    f"arrival for decision {arrival.decision_index} at {arrival.node_id!r}, but that decision "
                    f"was already observed at {known.node_reached!r}",
                    text,
                )
                return
            self.observation_pub.publish(string_msg(known))  # idempotent repeat: re-publish, don't re-check
            return
        expected = len(episode.observations)
        if arrival.decision_index > expected:
            if len(episode.ahead) < EPISODE_HISTORY_DEPTH:
                episode.ahead.setdefault(arrival.decision_index, (arrival, text))
            self.get_logger().warning(
                f"arrival for decision {arrival.decision_index} kept until decision {expected} arrives"
            )
            return
        verdict, why = self.goals.judge(arrival)
        if verdict is Verdict.REJECT:
            self.errors.report(topics.ARRIVAL.name, why, text)
            return
        if verdict is Verdict.WAIT:
            if keep_waiting(episode.before_goal, arrival, text):
                self.get_logger().info(f"arrival {arrival.decision_index} at {arrival.node_id} waits for goal "
                                       f"{arrival.decision_index} of the planner")
            else:
                self.errors.report(topics.ARRIVAL.name, f"arrival {arrival.decision_index} dropped: "
                                   f"{len(episode.before_goal)} arrivals already wait for that decision's goal", text)
            return
        episode.before_goal = [item for item in episode.before_goal if item[0].decision_index > expected]
        if self._check(episode, arrival, text):
            following = episode.ahead.pop(len(episode.observations), None)
            if following is not None:
                self._handle_arrival(*following)

    def _on_goal(self, msg: String) -> None:
        """A planner goal: where its decision's arrival may be checked; arrivals waiting for it go on."""
        goal = self.errors.decode(topics.LEAF_GOAL.name, msg.data, messages.LeafGoal)
        if goal is None:
            return
        self.goals.add(goal)
        episode = self.episode
        if episode is None or goal.episode_id != episode.request.episode_id or not episode.before_goal:
            return
        waiting, episode.before_goal = episode.before_goal, []
        for arrival, text in waiting:
            if self.episode is episode:
                self._handle_arrival(arrival, text)

    def _check(self, episode: _Episode, arrival: messages.Arrival, text: str) -> bool:
        """Check the arrival's container (the next decision); False (reported, nothing checked) if illegal."""
        world = episode.world
        observed = world.observed
        if arrival.node_id not in observed:
            self.errors.report(topics.ARRIVAL.name, f"arrival at unknown node {arrival.node_id!r}", text)
            return False
        if arrival.node_id not in observed.candidate_leaves():
            self.errors.report(
                topics.ARRIVAL.name, f"arrival at {arrival.node_id!r}, which is not an unexplored container", text
            )
            return False
        if arrival.reached:
            reveal = world.check(arrival.node_id)
            episode.seq += 1
            delta = messages.delta_between(
                observed, world.observed, episode.seq, self.house.id, episode_id=episode.request.episode_id,
                sim_instance=self.instance,
            )
            self.graph_pub.publish(string_msg(delta))
            observation = messages.Observation(
                episode_id=episode.request.episode_id,
                decision_index=arrival.decision_index,
                node_reached=arrival.node_id,
                found=reveal.found,
                revealed_node_ids=tuple(reveal.revealed_ids),
                path_length_m=arrival.path_length_m,
                reached=True,
                reason="",
                graph_seq=episode.seq,
                sim_instance=self.instance,
                house_id=self.house.id,
            )
        else:
            # Unreachable: no check, no delta; the planner marks the leaf tried (as the episode runner does).
            observation = messages.Observation(
                episode_id=episode.request.episode_id,
                decision_index=arrival.decision_index,
                node_reached=arrival.node_id,
                found=False,
                revealed_node_ids=(),
                path_length_m=arrival.path_length_m if math.isfinite(arrival.path_length_m) else 0.0,
                reached=False,
                reason=arrival.reason or "goal unreachable",
                graph_seq=episode.seq,
                sim_instance=self.instance,
                house_id=self.house.id,
            )
        episode.observations[arrival.decision_index] = observation
        self.observation_pub.publish(string_msg(observation))
        self.get_logger().info(
            f"decision {arrival.decision_index}: {arrival.node_id} "
            + (("FOUND " + episode.request.target) if observation.found else
               ("not here" if observation.reached else f"unreachable ({observation.reason})"))
            + f", graph seq {episode.seq}"
        )
        return True


def main() -> None:
    main_for(SimNode)


if __name__ == "__main__":
    main()

"""Household sim node: the world's single source of truth over ROS.

It holds the ground-truth house and, per episode, a ``World``. It publishes the floor plan
(latched), a scene-graph snapshot when a search request starts an episode, then one delta per
check. It is also the authority on observations: the executor only reports an ``Arrival``
(reached or not, distance driven); the sim checks the container with ``World.check`` and publishes
the ``Observation`` (found, revealed ids, ``graph_seq`` of the delta that carries the reveal).
Why here: only the sim knows the ground truth, so "found" is never computed from a partial copy.

Repeated arrivals for an already checked decision (a restarted executor re-driving a latched goal)
are idempotent: the stored observation is re-published and nothing is re-checked.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from pathlib import Path

from rclpy.node import Node
from std_msgs.msg import String

from prophec_msgs_py import messages, topics
from prophec_msgs_py.house import House
from prophec_msgs_py.ros_adapter import (
    ErrorReporter,
    NodeConfigError,
    declare_config,
    grid_to_msg,
    main_for,
    make_publisher,
    make_subscription,
    string_msg,
)
from prophec_msgs_py.search import Scenario
from prophec_sim.generator import DEFAULT_HOUSE_SEED
from prophec_sim.world import World, WorldError


@dataclass(frozen=True)
class SimConfig:
    """Parameters of the household sim node."""

    house_seed: int = field(default=DEFAULT_HOUSE_SEED, metadata={"description": "seed of the generated house (dataset_file empty)"})
    dataset_file: str = field(default="", metadata={"description": "data-set house JSON file; '' = generated house"})
    scenario: str = field(
        default="",
        metadata={"description": "'' = the request's scenario; else fully_known|partially_observed, and requests "
                                 "for the other scenario are rejected"},
    )
    start_room: str = field(
        default="", metadata={"description": "start room id when the request names none; '' = the first room"}
    )

    def validate(self) -> SimConfig:
        if self.house_seed < 0:
            raise ValueError(f"house_seed: {self.house_seed} must be >= 0")
        valid = {s.value for s in Scenario}
        if self.scenario and self.scenario not in valid:
            raise ValueError(f"scenario: {self.scenario!r} is not one of {sorted(valid)} (or '')")
        if self.dataset_file and not Path(self.dataset_file).is_file():
            raise ValueError(f"dataset_file: {self.dataset_file!r} is not a readable file")
        return self


def load_house(config: SimConfig) -> House:
    """The configured house; any loader fault becomes a ``NodeConfigError`` naming the source."""
    try:
        if config.dataset_file:
            from prophec_msgs_py.dataset import load_house as load_dataset_house

            return load_dataset_house(Path(config.dataset_file))
        from prophec_sim.generator import generate_house

        return generate_house(config.house_seed)
    except (ValueError, OSError) as exc:
        source = config.dataset_file or f"generator seed {config.house_seed}"
        raise NodeConfigError(f"cannot load the house from {source}: {exc}") from exc


@dataclass
class _Episode:
    request: messages.SearchRequest
    world: World
    start_room: str
    seq: int = -1  # seq of the last published update; the episode's snapshot is seq 0
    observations: dict[int, messages.Observation] = field(default_factory=dict)


class SimNode(Node):
    def __init__(self) -> None:
        super().__init__(topics.SIM_NODE)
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
        make_subscription(self, topics.SEARCH_REQUEST, self._on_request)
        make_subscription(self, topics.ARRIVAL, self._on_arrival)
        make_subscription(self, topics.SNAPSHOT_REQUEST, self._on_snapshot_request)
        self.episode: _Episode | None = None
        self.map_pub.publish(grid_to_msg(self.house.grid, self.get_clock().now().to_msg()))
        self.get_logger().info(
            f"house {self.house.id} ({self.house.source}): {len(rooms)} rooms, "
            f"{len(self.house.graph)} nodes; waiting for a search request on {topics.SEARCH_REQUEST.name}"
        )

    # -- episode start ----------------------------------------------------------------------------

    def _on_request(self, msg: String) -> None:
        request = self.errors.decode(topics.SEARCH_REQUEST.name, msg.data, messages.SearchRequest)
        if request is None:
            return
        if self.episode is not None and request.episode_id == self.episode.request.episode_id:
            return  # the latched request again (e.g. a re-publishing user): nothing new
        if self.config.scenario and request.scenario.value != self.config.scenario:
            self.errors.report(
                topics.SEARCH_REQUEST.name,
                f"request {request.episode_id!r} asks for scenario {request.scenario.value}, "
                f"this sim serves {self.config.scenario}",
                msg.data,
            )
            return
        start_room = request.start_room or self.config.start_room or self.house.rooms()[0]
        if start_room not in self.house.rooms():
            self.errors.report(
                topics.SEARCH_REQUEST.name,
                f"request {request.episode_id!r}: start_room {start_room!r} is not a room of house {self.house.id}",
                msg.data,
            )
            return
        try:
            world = World(self.house, request.scenario, start_room, request.target)
        except (WorldError, ValueError) as exc:
            self.errors.report(topics.SEARCH_REQUEST.name, f"request {request.episode_id!r}: {exc}", msg.data)
            return
        self.episode = _Episode(request, world, start_room)
        self._publish_snapshot("episode start")
        self.get_logger().info(
            f"episode {request.episode_id}: find {request.target!r} ({request.scenario.value}, "
            f"{request.method.value}) from {start_room}"
        )

    def _publish_snapshot(self, why: str) -> None:
        episode = self.episode
        assert episode is not None
        episode.seq += 1
        update = messages.snapshot_of(
            episode.world.observed, episode.seq, self.house.id, episode_id=episode.request.episode_id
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
        episode = self.episode
        if episode is None or arrival.episode_id != episode.request.episode_id:
            current = episode.request.episode_id if episode else "none"
            self.errors.report(
                topics.ARRIVAL.name, f"arrival for episode {arrival.episode_id!r}, current episode is {current!r}",
                msg.data,
            )
            return
        known = episode.observations.get(arrival.decision_index)
        if known is not None:
            if known.node_reached != arrival.node_id:
                self.errors.report(
                    topics.ARRIVAL.name,
                    f"arrival for decision {arrival.decision_index} at {arrival.node_id!r}, but that decision "
                    f"was already observed at {known.node_reached!r}",
                    msg.data,
                )
                return
            self.observation_pub.publish(string_msg(known))  # idempotent repeat: re-publish, don't re-check
            return
        expected = len(episode.observations)
        if arrival.decision_index != expected:
            self.errors.report(
                topics.ARRIVAL.name,
                f"arrival for decision {arrival.decision_index} out of order: the next decision is {expected}",
                msg.data,
            )
            return
        world = episode.world
        observed = world.observed
        if arrival.node_id not in observed:
            self.errors.report(topics.ARRIVAL.name, f"arrival at unknown node {arrival.node_id!r}", msg.data)
            return
        if arrival.node_id not in observed.candidate_leaves():
            self.errors.report(
                topics.ARRIVAL.name, f"arrival at {arrival.node_id!r}, which is not an unexplored container", msg.data
            )
            return
        if arrival.reached:
            reveal = world.check(arrival.node_id)
            episode.seq += 1
            delta = messages.delta_between(
                observed, world.observed, episode.seq, self.house.id, episode_id=episode.request.episode_id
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
            )
        episode.observations[arrival.decision_index] = observation
        self.observation_pub.publish(string_msg(observation))
        self.get_logger().info(
            f"decision {arrival.decision_index}: {arrival.node_id} "
            + (("FOUND " + episode.request.target) if observation.found else
               ("not here" if observation.reached else f"unreachable ({observation.reason})"))
            + f", graph seq {episode.seq}"
        )


def main() -> None:
    main_for(SimNode)


if __name__ == "__main__":
    main()

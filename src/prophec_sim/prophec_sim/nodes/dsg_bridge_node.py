"""``dsg_bridge`` node: the planner and executor on a Hydra (Spark-DSG) graph instead of the sim.

It loads a Spark-DSG file (``dsg_file``) or receives Hydra's live graph over ZMQ (``zmq_url``, a
``spark_dsg.zmq.DsgReceiver``), converts each graph with ``prophec_msgs_py.spark_dsg_convert``
(``container_list``: YAML of the furniture labels), and publishes what the sim would: a snapshot on
/prophec/scene_graph when a search request starts an episode, one delta per completed check, the
``Observation`` for each ``Arrival``, and the floor plans. A file is the house's ground truth: each
episode hides what the robot has not looked at, by the world rule ``prophec_episode --dsg-file`` runs
(the request's scenario), so both make the same decisions; a live graph is what Hydra has seen (found
computed from the graph; see ``prophec_sim.hydra.bridge`` for when a check is complete). A request's
start room may name a room by id (``kitchen0``) or by its Spark-DSG symbol (``R0``). A Spark-DSG graph
has no floor plan, so a grid is all free over the extent of its nodes plus ``map_margin_m``
(``prophec_sim.hydra.bridge_maps``): a floor-less graph gets one on /prophec/map; a graph with floors
gets one per floor on /prophec/map/<floor_id>, each announced by a MapInfo carrying its ``MapFloor``
(the sim's announcement, ``floor_maps.map_floors``), with the ground floor also on /prophec/map, so
the executor routes across floors with stairs and lift costs as for the sim. Graphs that do not
convert, and arrivals the bridge cannot serve, are reported on /prophec/errors; the node keeps its
last good graph.

Cancels (``CancelRequest``, as the sim honours them): a cancelled episode ends here at once: its
pending check is dropped (no delta, no observation after the cancel), its arrivals and snapshot
requests are ignored, and a request that comes after its own cancel does not start.
"""

from __future__ import annotations

import time
from collections.abc import Mapping
from dataclasses import dataclass, field, replace
from pathlib import Path
from types import MappingProxyType
from typing import Any

from rclpy.node import Node
from rclpy.publisher import Publisher
from std_msgs.msg import String

from prophec_msgs_py import messages, topics
from prophec_msgs_py.episode_ids import RequestLedger, RequestOrder
from prophec_msgs_py.ros.adapter import (
    CancelWatch,
    ErrorReporter,
    NodeConfigError,
    configure_security,
    declare_config,
    grid_to_msg,
    map_info_of,
    main_for,
    make_publisher,
    make_subscription,
    string_msg,
)
from prophec_msgs_py.ros.request_intake import new_request
from prophec_msgs_py.scene_graph import SceneGraph
from prophec_msgs_py.sim_identity import new_instance_id
from prophec_msgs_py.house import House
from prophec_msgs_py.spark_dsg_convert import DsgConvertError, ImportRules, load_dsg
from prophec_sim.hydra.bridge import (
    DEFAULT_SETTLE_S,
    LIVE_HOUSE_ID,
    BridgeEpisode,
    BridgeError,
    LiveGraph,
    live_graph,
)
from prophec_sim.hydra.ground_truth import house_from_dsg
from prophec_sim.hydra.bridge_maps import BridgeMapError, FloorPlan, PublishedPlans, bridge_house, floor_plans

#: The node's name (its parameters live under ``/dsg_bridge``).
NODE_NAME = topics.DSG_BRIDGE_NODE
#: The ZMQ topic pseudo-name used in error reports about received graphs.
ZMQ_SOURCE = "zmq"
#: ZMQ poll timeout per timer tick (ms): 0 = never block inside the callback.
ZMQ_POLL_TIMEOUT_MS = 0
#: The URL the parameter descriptions and errors give as an example (Hydra's default DsgSender port).
EXAMPLE_ZMQ_URL = "tcp://127.0.0.1:8001"


@dataclass(frozen=True)
class BridgeConfig:
    """Parameters of the dsg_bridge node."""

    dsg_file: str = field(default="", metadata={"description": "Spark-DSG graph file (.json or binary); '' = use zmq_url"})
    zmq_url: str = field(default="", metadata={"description": f"ZMQ URL of Hydra's DsgSender, e.g. {EXAMPLE_ZMQ_URL}; '' = use dsg_file"})
    container_list: str = field(default="", metadata={"description": "YAML 'containers: [...]'; '' = household furniture"})
    settle_s: float = field(default=DEFAULT_SETTLE_S, metadata={
        "description": "seconds of an unchanged live graph (zmq_url) that complete a check; a file's checks complete at once"})
    poll_period_s: float = field(default=0.05, metadata={"description": "period of the ZMQ poll and check timer (s)"})
    map_resolution_m: float = field(default=0.05, metadata={"description": "cell size of the all-free maps (m)"})
    map_margin_m: float = field(default=2.0,
                                metadata={"description": "free margin around the graph's (a floor's) extent (m)"})

    def validate(self) -> BridgeConfig:
        if bool(self.dsg_file) == bool(self.zmq_url):
            given = "both are set" if self.dsg_file else "neither is set"
            raise ValueError(f"set exactly one of dsg_file (a Spark-DSG graph file) and zmq_url (Hydra's DsgSender), "
                             f"{given}: e.g. -p dsg_file:=graph.json or -p zmq_url:={EXAMPLE_ZMQ_URL}")
        if self.dsg_file and not Path(self.dsg_file).is_file():
            raise ValueError(f"dsg_file: {self.dsg_file!r} is not a readable file")
        for name in ("settle_s", "poll_period_s", "map_resolution_m", "map_margin_m"):
            if not getattr(self, name) > 0:
                raise ValueError(f"{name}: {getattr(self, name)} must be > 0")
        return self


class DsgBridgeNode(Node):
    def __init__(self) -> None:
        super().__init__(NODE_NAME)
        configure_security(self)  # secure/keystore/enclave parameters: sign and verify from here on
        self.config: BridgeConfig = declare_config(self, BridgeConfig)
        try:
            self.rules = ImportRules.from_yaml(self.config.container_list) if self.config.container_list else ImportRules()
        except DsgConvertError as exc:
            raise NodeConfigError(f"container_list: {exc}") from exc
        self.errors = ErrorReporter(self, topics.ERRORS)
        self.graph_pub = make_publisher(self, topics.SCENE_GRAPH)
        self.observation_pub = make_publisher(self, topics.OBSERVATION)
        self.map_pub = make_publisher(self, topics.MAP)
        #: This bridge's identity on the map it announces (``prophec_msgs_py.sim_identity``).
        self.instance = new_instance_id(topics.DSG_BRIDGE_NODE)
        self.map_info_pub = make_publisher(self, topics.MAP_INFO)
        self.live: SceneGraph | None = None
        #: The live graph's Spark-DSG room symbols -> room ids (a request may name either).
        self.room_aliases: Mapping[str, str] = MappingProxyType({})
        #: A file's ground truth (``dsg_file``): episodes run the world rule on it. None for ZMQ.
        self.truth: House | None = None
        self.house_id = LIVE_HOUSE_ID
        #: The floor plans sent so far (a floor's grid is replaced when the graph outgrows it).
        self.plans = PublishedPlans()
        #: Floor map topic -> publisher, created as floors appear in the live graph.
        self.floor_pubs: dict[str, Publisher] = {}
        self.episode: BridgeEpisode | None = None
        self.waiting_request: tuple[messages.SearchRequest, RequestOrder] | None = None
        #: Requests seen and the newest-issued order: the suite's one preemption rule (``episode_ids``).
        self.ledger = RequestLedger()
        self.receiver = None
        if self.config.dsg_file:
            try:
                dsg = load_dsg(self.config.dsg_file)
                imported = self._set_live(dsg)
                self.truth = house_from_dsg(dsg, self.config.dsg_file, imported=imported.imported)
            except (DsgConvertError, BridgeMapError) as exc:
                raise NodeConfigError(f"dsg_file: {exc}") from exc
        else:
            from spark_dsg.zmq import DsgReceiver

            self.receiver = DsgReceiver(self.config.zmq_url)
        self.cancels = CancelWatch(self, self.errors, self._on_cancel, sends=False)
        make_subscription(self, topics.SEARCH_REQUEST, self._on_request)
        make_subscription(self, topics.ARRIVAL, self._on_arrival)
        make_subscription(self, topics.SNAPSHOT_REQUEST, self._on_snapshot_request)
        self.create_timer(self.config.poll_period_s, self._tick)
        source = self.config.dsg_file or self.config.zmq_url
        self.get_logger().info(f"bridging Spark-DSG graphs from {source}; waiting for a search request")

    # -- the live graph ----------------------------------------------------------------------------

    def _set_live(self, dsg: object) -> LiveGraph:
        """Convert a received graph and make it the live graph, publishing the floor plans it needs
        (a grown extent, a new or changed floor; each grid after the MapInfo announcing it, as the
        sim). Raises ``DsgConvertError`` or ``BridgeMapError`` and keeps the last good graph."""
        live = live_graph(dsg, self.rules)
        plans = floor_plans(bridge_house(live.house_id, live.graph, self.config.map_resolution_m,
                                         self.config.map_margin_m))
        for warning in live.imported.warnings:
            self.get_logger().warning(f"Spark-DSG import: {warning}")
        self.house_id = live.house_id
        self.live = live.graph
        self.room_aliases = live.imported.room_aliases
        for plan in self.plans.update(plans):
            self._publish_plan(plan)
        if self.episode is not None:
            self.episode.on_live_graph(live.graph, time.monotonic())
        return live

    def _publish_plan(self, plan: FloorPlan) -> None:
        """One plan out: its MapInfo first, then the grid on its floor's topic (and ``map``)."""
        grid_msg = grid_to_msg(plan.grid, self.get_clock().now().to_msg())
        info = replace(map_info_of(grid_msg, self.instance, self.house_id), floor=plan.floor)
        self.map_info_pub.publish(string_msg(info))
        if plan.floor is None or plan.floor.index == 0:
            self.map_pub.publish(grid_msg)  # a building's ground floor is also ``map``, as from the sim
        if plan.floor is not None:
            spec = topics.floor_map_topic(plan.floor.floor_id)
            if spec.name not in self.floor_pubs:
                self.floor_pubs[spec.name] = make_publisher(self, spec)
            self.floor_pubs[spec.name].publish(grid_msg)
            self.get_logger().info(f"floor {plan.floor.index} of {plan.floor.count} ({plan.floor.floor_id}): "
                                   f"{plan.grid.width} x {plan.grid.height} all-free grid on {spec.name}")

    def _tick(self) -> None:
        if self.receiver is not None:
            try:
                if self.receiver.recv(ZMQ_POLL_TIMEOUT_MS):
                    self._set_live(self.receiver.graph)
            except (DsgConvertError, RuntimeError, ValueError) as exc:  # a corrupt binary fails inside recv
                self.errors.report(ZMQ_SOURCE, f"graph from {self.config.zmq_url} not converted: {exc}")
        if self.waiting_request is not None and self.live is not None:
            judged, self.waiting_request = self.waiting_request, None
            self._start(*judged)
        if self.episode is not None:
            done = self.episode.poll(time.monotonic())
            if done is not None:
                update, observation = done
                self.graph_pub.publish(string_msg(update))
                self.observation_pub.publish(string_msg(observation))
                self.get_logger().info(
                    f"decision {observation.decision_index}: {observation.node_reached} "
                    + ("FOUND " + self.episode.request.target if observation.found else "not here")
                    + f", graph seq {observation.graph_seq}"
                )

    # -- episodes -----------------------------------------------------------------------------------

    def _on_request(self, msg: String, msg_info: Any) -> None:
        """A search request, admitted as the sim admits it (``ros.request_intake.new_request``: repeats and
        requests issued before the newest one seen do not start an episode), so the bridge, planner
        and executor agree on the running episode whatever order requests arrive in."""
        judged = new_request(self, self.errors, self.ledger, msg.data, msg_info)
        if judged is None:
            return
        if self.live is None:
            self.waiting_request = judged  # started by the first graph that arrives
            return
        self._start(*judged)

    def _on_cancel(self, cancel: messages.CancelRequest) -> None:
        """End the cancelled episode here: nothing more is published for it (its pending check included)."""
        episode = self.episode
        if episode is not None and episode.request.episode_id == cancel.episode_id:
            self.episode = None
            self.get_logger().info(f"episode {cancel.episode_id} cancelled by {cancel.requester}: ended, "
                                   f"{len(episode.observations)} checks answered")
        waiting = self.waiting_request
        if waiting is not None and waiting[0].episode_id == cancel.episode_id:
            self.waiting_request = None
            self.get_logger().info(f"request {cancel.episode_id} cancelled before a graph came: not started")

    def _start(self, request: messages.SearchRequest, order: RequestOrder) -> None:
        assert self.live is not None
        cancel = self.cancels.cancelled(request.episode_id)
        if cancel is not None:
            self.ledger.accept(request, order)  # seen: a repeat of it is a repeat, not a new episode
            self.get_logger().info(f"request {request.episode_id} not started: cancelled by {cancel.requester}")
            return
        try:
            self.episode, snapshot = BridgeEpisode.start(request, self.house_id, self.live, self.config.settle_s,
                                                         self.room_aliases, self.truth)
        except BridgeError as exc:
            self.errors.report(topics.SEARCH_REQUEST.name, str(exc))
            return
        self.ledger.accept(request, order)
        self.graph_pub.publish(string_msg(snapshot))
        self.get_logger().info(f"episode {request.episode_id}: find {request.target!r} from "
                               f"{self.episode.start_room}; snapshot of {len(self.episode.published)} nodes")

    def _on_arrival(self, msg: String) -> None:
        arrival = self.errors.decode(topics.ARRIVAL.name, msg.data, messages.Arrival)
        if arrival is None:
            return
        if self.cancels.cancelled(arrival.episode_id) is not None:
            self.get_logger().info(f"arrival {arrival.decision_index} of cancelled episode {arrival.episode_id} ignored")
            return
        if self.episode is None:
            return
        try:
            answer = self.episode.on_arrival(arrival, time.monotonic())
        except BridgeError as exc:
            self.errors.report(topics.ARRIVAL.name, str(exc), msg.data)
            return
        if answer is not None:
            self.observation_pub.publish(string_msg(answer))

    def _on_snapshot_request(self, msg: String) -> None:
        request = self.errors.decode(topics.SNAPSHOT_REQUEST.name, msg.data, messages.SnapshotRequest)
        if request is None:
            return
        if self.episode is None:
            self.get_logger().info(f"snapshot request of {request.requester} not answered: no episode runs")
            return
        self.graph_pub.publish(string_msg(self.episode.snapshot()))


def main() -> None:
    main_for(DsgBridgeNode)


if __name__ == "__main__":
    main()

"""``dsg_bridge`` node: the planner and executor on a Hydra (Spark-DSG) graph instead of the sim.

It loads a Spark-DSG file (``dsg_file``) or receives Hydra's live graph over ZMQ (``zmq_url``, a
``spark_dsg.zmq.DsgReceiver``), converts each graph with ``prophec_msgs_py.spark_dsg_convert``
(``container_list``: YAML of the furniture labels), and publishes what the sim would: a snapshot on
/prophec/scene_graph when a search request starts an episode, one delta per completed check, the
``Observation`` for each ``Arrival`` (found computed from the graph: see
``prophec_sim.hydra.bridge`` for when a check is complete), and a floor plan on /prophec/map. A
Spark-DSG graph has no floor plan, so the map is all free over the graph's extent plus
``map_margin_m``: the executor's A* then drives straight lines. Graphs that do not convert, and
arrivals the bridge cannot serve, are reported on /prophec/errors; the node keeps its last good graph.
"""

from __future__ import annotations

import time
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
from rclpy.node import Node
from std_msgs.msg import String

from prophec_msgs_py import messages, topics
from prophec_msgs_py.occupancy_grid import OccupancyGrid
from prophec_msgs_py.ros_adapter import (
    ErrorReporter,
    NodeConfigError,
    declare_config,
    grid_to_msg,
    map_info_of,
    main_for,
    make_publisher,
    make_subscription,
    string_msg,
)
from prophec_msgs_py.scene_graph import SceneGraph
from prophec_msgs_py.sim_identity import new_instance_id
from prophec_msgs_py.spark_dsg_convert import DsgConvertError, ImportRules, load_dsg
from prophec_sim.hydra.bridge import DEFAULT_SETTLE_S, LIVE_HOUSE_ID, BridgeEpisode, BridgeError, live_graph

#: The node's name (its parameters live under ``/dsg_bridge``).
NODE_NAME = topics.DSG_BRIDGE_NODE
#: The ZMQ topic pseudo-name used in error reports about received graphs.
ZMQ_SOURCE = "zmq"
#: ZMQ poll timeout per timer tick (ms): 0 = never block inside the callback.
ZMQ_POLL_TIMEOUT_MS = 0


@dataclass(frozen=True)
class BridgeConfig:
    """Parameters of the dsg_bridge node."""

    dsg_file: str = field(default="", metadata={"description": "Spark-DSG graph file (.json or binary); '' = use zmq_url"})
    zmq_url: str = field(default="", metadata={"description": "ZMQ URL of Hydra's DsgSender, e.g. tcp://127.0.0.1:8001"})
    container_list: str = field(default="", metadata={"description": "YAML 'containers: [...]'; '' = household furniture"})
    settle_s: float = field(default=DEFAULT_SETTLE_S,
                            metadata={"description": "seconds of an unchanged live graph that complete a check"})
    poll_period_s: float = field(default=0.05, metadata={"description": "period of the ZMQ poll and check timer (s)"})
    map_resolution_m: float = field(default=0.05, metadata={"description": "cell size of the all-free map (m)"})
    map_margin_m: float = field(default=2.0, metadata={"description": "free margin around the graph's extent (m)"})

    def validate(self) -> BridgeConfig:
        if bool(self.dsg_file) == bool(self.zmq_url):
            raise ValueError("set exactly one of dsg_file and zmq_url")
        if self.dsg_file and not Path(self.dsg_file).is_file():
            raise ValueError(f"dsg_file: {self.dsg_file!r} is not a readable file")
        for name in ("settle_s", "poll_period_s", "map_resolution_m", "map_margin_m"):
            if not getattr(self, name) > 0:
                raise ValueError(f"{name}: {getattr(self, name)} must be > 0")
        return self


def free_map(graph: SceneGraph, resolution_m: float, margin_m: float) -> OccupancyGrid:
    """An all-free grid covering every node's position and stand point plus ``margin_m``."""
    points = [p for n in graph for p in (n.position, n.stand_point)]
    xs, ys = [p[0] for p in points], [p[1] for p in points]
    low_x, low_y = min(xs) - margin_m, min(ys) - margin_m
    width = int(np.ceil((max(xs) + margin_m - low_x) / resolution_m)) + 1
    height = int(np.ceil((max(ys) + margin_m - low_y) / resolution_m)) + 1
    return OccupancyGrid(np.zeros((height, width), dtype=bool), resolution_m, (low_x, low_y))


class DsgBridgeNode(Node):
    def __init__(self) -> None:
        super().__init__(NODE_NAME)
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
        self.house_id = LIVE_HOUSE_ID
        self.map_extent: tuple[float, float, float, float] | None = None
        self.episode: BridgeEpisode | None = None
        self.waiting_request: messages.SearchRequest | None = None
        self.receiver = None
        if self.config.dsg_file:
            try:
                dsg = load_dsg(self.config.dsg_file)
                self._set_live(dsg)
            except DsgConvertError as exc:
                raise NodeConfigError(f"dsg_file: {exc}") from exc
        else:
            from spark_dsg.zmq import DsgReceiver

            self.receiver = DsgReceiver(self.config.zmq_url)
        make_subscription(self, topics.SEARCH_REQUEST, self._on_request)
        make_subscription(self, topics.ARRIVAL, self._on_arrival)
        make_subscription(self, topics.SNAPSHOT_REQUEST, self._on_snapshot_request)
        self.create_timer(self.config.poll_period_s, self._tick)
        source = self.config.dsg_file or self.config.zmq_url
        self.get_logger().info(f"bridging Spark-DSG graphs from {source}; waiting for a search request")

    # -- the live graph ----------------------------------------------------------------------------

    def _set_live(self, dsg: object) -> None:
        """Convert a received graph (raises ``DsgConvertError``) and make it the live graph."""
        live = live_graph(dsg, self.rules)
        for warning in live.imported.warnings:
            self.get_logger().warning(f"Spark-DSG import: {warning}")
        self.house_id = live.house_id
        self.live = live.graph
        self._publish_map_if_grown(live.graph)
        if self.episode is not None:
            self.episode.on_live_graph(live.graph, time.monotonic())

    def _publish_map_if_grown(self, graph: SceneGraph) -> None:
        grid = free_map(graph, self.config.map_resolution_m, self.config.map_margin_m)
        extent = (grid.origin[0], grid.origin[1], grid.width * grid.resolution_m, grid.height * grid.resolution_m)
        old = self.map_extent
        if old is None or extent[0] < old[0] or extent[1] < old[1] or extent[0] + extent[2] > old[0] + old[2] \
                or extent[1] + extent[3] > old[1] + old[3]:
            self.map_extent = extent
            grid_msg = grid_to_msg(grid, self.get_clock().now().to_msg())
            self.map_info_pub.publish(string_msg(map_info_of(grid_msg, self.instance, self.house_id)))
            self.map_pub.publish(grid_msg)

    def _tick(self) -> None:
        if self.receiver is not None:
            try:
                if self.receiver.recv(ZMQ_POLL_TIMEOUT_MS):
                    self._set_live(self.receiver.graph)
            except (DsgConvertError, RuntimeError, ValueError) as exc:  # a corrupt binary fails inside recv
                self.errors.report(ZMQ_SOURCE, f"graph from {self.config.zmq_url} not converted: {exc}")
        if self.waiting_request is not None and self.live is not None:
            request, self.waiting_request = self.waiting_request, None
            self._start(request)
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

    def _on_request(self, msg: String) -> None:
        request = self.errors.decode(topics.SEARCH_REQUEST.name, msg.data, messages.SearchRequest)
        if request is None:
            return
        if self.episode is not None and request.episode_id == self.episode.request.episode_id:
            return  # the latched request again
        if self.live is None:
            self.waiting_request = request  # started by the first graph that arrives
            return
        self._start(request)

    def _start(self, request: messages.SearchRequest) -> None:
        assert self.live is not None
        try:
            self.episode, snapshot = BridgeEpisode.start(request, self.house_id, self.live, self.config.settle_s)
        except BridgeError as exc:
            self.errors.report(topics.SEARCH_REQUEST.name, str(exc))
            return
        self.graph_pub.publish(string_msg(snapshot))
        self.get_logger().info(f"episode {request.episode_id}: find {request.target!r} from "
                               f"{self.episode.start_room}; snapshot of {len(self.episode.published)} nodes")

    def _on_arrival(self, msg: String) -> None:
        arrival = self.errors.decode(topics.ARRIVAL.name, msg.data, messages.Arrival)
        if arrival is None or self.episode is None:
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
        if request is not None and self.episode is not None:
            self.graph_pub.publish(string_msg(self.episode.snapshot()))


def main() -> None:
    main_for(DsgBridgeNode)


if __name__ == "__main__":
    main()

"""Managed nodes: with ``autostart:=false`` the suite waits for lifecycle transitions, driven here
through the standard ``lifecycle_msgs`` services (what ``ros2 lifecycle set`` and nav2's lifecycle
manager call): configure -> activate runs an episode; deactivate, cleanup, configure again and
shutdown behave; a configure with a bad parameter fails and leaves the node alive and unconfigured.
"""

from __future__ import annotations

from typing import Any

import pytest

from ros_harness import Probe, ProcessGroup

from prophec_msgs_py import messages, topics
from prophec_msgs_py.search import EpisodeState, Method, PlannerConfig, Scenario
from prophec_sim.processes.node_specs import SUITE_NODES

STARTUP_TIMEOUT_S = 60.0
SERVICE_TIMEOUT_S = 15.0
EPISODE_TIMEOUT_S = 90.0
#: How long the probe listens for output an inactive suite must not produce (s).
INACTIVE_LISTEN_S = 2.0
#: Node-graph updates (a destroyed publisher disappearing) take about 1.7 s here.
GRAPH_UPDATE_TIMEOUT_S = 15.0
HOUSE_SEED = 7
#: Name of the in-process managed node whose destruction is checked (no suite node has it).
DESTROYED_NODE = "destroy_check"


class Lifecycle:
    """Clients of one node's ``get_state`` and ``change_state`` services."""

    def __init__(self, probe: Probe, node_name: str) -> None:
        from lifecycle_msgs.srv import ChangeState, GetState

        self.probe = probe
        self.get_client = probe.node.create_client(GetState, f"/{node_name}/get_state")
        self.change_client = probe.node.create_client(ChangeState, f"/{node_name}/change_state")

    def wait(self) -> bool:
        return bool(self.probe.spin_until(
            lambda: self.get_client.service_is_ready() and self.change_client.service_is_ready(), STARTUP_TIMEOUT_S))

    def _call(self, client: Any, request: Any) -> Any:
        future = client.call_async(request)
        assert self.probe.spin_until(future.done, SERVICE_TIMEOUT_S), "lifecycle service unanswered"
        return future.result()

    def state(self) -> str:
        from lifecycle_msgs.srv import GetState

        return str(self._call(self.get_client, GetState.Request()).current_state.label)

    def change(self, transition: str) -> bool:
        from lifecycle_msgs.msg import Transition
        from lifecycle_msgs.srv import ChangeState

        request = ChangeState.Request()
        request.transition.id = getattr(Transition, f"TRANSITION_{transition.upper()}")
        return bool(self._call(self.change_client, request).success)


@pytest.mark.ros
def test_transitions_through_the_lifecycle_services(group: ProcessGroup) -> None:
    group.start_suite(params={topics.SIM_NODE: {"house_seed": HOUSE_SEED, "autostart": False},
                              topics.PLANNER_NODE: {"autostart": False},
                              topics.EXECUTOR_NODE: {"speed_mps": 0.0, "autostart": False}})
    probe = Probe("probe_lifecycle")
    try:
        nodes = {spec.node_name: Lifecycle(probe, spec.node_name) for spec in SUITE_NODES}
        assert all(node.wait() for node in nodes.values()), group.logs()
        assert {name: node.state() for name, node in nodes.items()} == dict.fromkeys(nodes, "unconfigured")
        assert probe.node.count_subscribers(topics.SEARCH_REQUEST.name) == 0  # nothing made before configure

        for node in nodes.values():
            assert node.change("configure")
        assert {node.state() for node in nodes.values()} == {"inactive"}
        assert probe.wait_for_subscribers(topics.SEARCH_REQUEST, len(nodes), STARTUP_TIMEOUT_S), group.logs()
        request = messages.SearchRequest(episode_id="managed", target="book", method=Method.PROPHEC_DOMAIN,
                                         scenario=Scenario.PARTIALLY_OBSERVED, start_room="living_room0",
                                         planner=PlannerConfig(seed=3))
        probe.publish(topics.SEARCH_REQUEST, request)
        probe.spin_for(INACTIVE_LISTEN_S)
        assert probe.raw[topics.MAP.name] == [] and probe.of(topics.LEAF_GOAL) == [], "an inactive node published"
        assert probe.of(topics.SCENE_GRAPH) == [] and probe.of(topics.EPISODE_STATUS) == []

        for node in nodes.values():  # the request held while inactive is acted on now
            assert node.change("activate")
        assert {node.state() for node in nodes.values()} == {"active"}
        status = probe.wait_for_episode("managed", EPISODE_TIMEOUT_S)
        assert status is not None and status.state is EpisodeState.FOUND, group.logs()
        assert probe.raw[topics.MAP.name], "the sim publishes its map on activation"

        planner = nodes[topics.PLANNER_NODE]
        assert planner.change("deactivate") and planner.state() == "inactive"
        assert planner.change("cleanup") and planner.state() == "unconfigured"
        assert probe.spin_until(lambda: probe.node.count_publishers(topics.LEAF_GOAL.name) == 0,
                                GRAPH_UPDATE_TIMEOUT_S), "cleanup left the planner's publishers"
        assert planner.change("configure") and planner.state() == "inactive"  # parameters declared once, kept
        assert probe.spin_until(lambda: probe.node.count_publishers(topics.LEAF_GOAL.name) == 1,
                                GRAPH_UPDATE_TIMEOUT_S), "configure did not make the publishers again"
        assert planner.change("inactive_shutdown") and planner.state() == "finalized"
        assert not planner.change("activate")  # no way back from finalized
        assert all(process.running for process in group.nodes), group.logs()
    finally:
        probe.close()


@pytest.mark.ros
def test_configure_with_a_bad_parameter_fails_and_the_node_stays_up(group: ProcessGroup) -> None:
    process = group.start("prophec_sim.nodes.executor_node", "executor",
                          params={"autostart": False, "speed_mps": -2.0})
    probe = Probe("probe_lifecycle_bad")
    try:
        executor = Lifecycle(probe, topics.EXECUTOR_NODE)
        assert executor.wait(), process.output()
        assert not executor.change("configure")
        assert executor.state() == "unconfigured" and process.running
        assert "speed_mps" in process.output()
    finally:
        probe.close()


@pytest.mark.ros
def test_a_destroyed_managed_node_leaves_the_graph() -> None:
    """An in-process managed node (tests, composition) is gone from the graph once destroyed: a stale
    node of a suite node's name would answer the graph queries by that name."""
    import rclpy
    from rclpy.context import Context
    from std_msgs.msg import String

    from prophec_msgs_py.ros.managed_node import ManagedNode

    class Publishing(ManagedNode):
        def configure(self) -> None:
            self.create_publisher(String, DESTROYED_NODE, 1)

    def listed() -> bool:
        return (DESTROYED_NODE, topics.ROOT_NAMESPACE) in probe.node.get_node_names_and_namespaces()

    context = Context()
    rclpy.init(context=context)
    probe = Probe("probe_destroyed")
    try:
        node = Publishing(DESTROYED_NODE, context=context)
        assert probe.spin_until(listed, STARTUP_TIMEOUT_S), "the probe never saw the managed node"
        node.destroy_node()  # ``node`` stays referenced: leaving the graph must not wait for the collector
        assert probe.spin_until(lambda: not listed(), GRAPH_UPDATE_TIMEOUT_S), "a destroyed node stays in the graph"
    finally:
        probe.close()
        rclpy.try_shutdown(context=context)

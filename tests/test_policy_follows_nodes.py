"""The SROS2 permission policy (``prophec_msgs_py.security.policy.NODE_ROLES``) against the nodes'
real DDS endpoints: every prophec topic a running node publishes or subscribes to is granted to its
role, and every topic its role grants is one the node uses, so the policy cannot drift either way.

One run covers every role the suite starts: the sim in a multi-floor building (``home``: a map per
floor, so ``map/*`` is exercised), the planner and executor on it (they subscribe to each floor's
map once its MapInfo arrives), and a dsg_bridge in its own namespace on a Spark-DSG file of the same
building (no cross-talk with the sim; its names resolve under the namespace, as ``role_rules`` says),
and the ``prophec_search`` client's node (``SearchFollower``, in this process, in a namespace of its
own so it only waits for a suite and sends nothing). A floor-less house uses the same endpoints
without ``map/<floor_id>``. Endpoints a node creates later in an episode would not be seen: the
nodes create all of theirs when configured, except the floor maps, which each creates when the sim's
MapInfo of that floor arrives: the test waits for those announcements first, then for the graph to
show the subscriptions they cause.

Why the graph and not the code: the graph is what DDS Security checks a grant against, after
namespaces, remaps and helpers such as ``CancelWatch`` have added their endpoints.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path

import pytest
from ros_harness import Probe, ProcessGroup

from prophec_msgs_py import messages, topics
from prophec_msgs_py.security import policy
from prophec_msgs_py.security.topic_expression import matches

#: Multi-floor building preset and seed of the sim and of the bridge's graph file.
BUILDING = "home"
BUILDING_SEED = 0
#: Namespace of the dsg_bridge (the sim owns the root namespace's maps).
BRIDGE_NAMESPACE = "/bridge_check"
#: Namespace of the client: no suite there, so it waits and never sends its request.
CLIENT_NAMESPACE = "/client_check"
#: The client's request (never sent: only its node's endpoints are read).
CLIENT_TARGET = "book"
#: Start-up, configure/activate and discovery of four nodes on a loaded 2-core machine (s).
STARTUP_TIMEOUT_S = 30.0
#: Nodes that subscribe to ``search_request`` in the root namespace (sim, planner, executor).
ROOT_SUITE_SIZE = 3

BRIDGE = "prophec_sim.nodes.dsg_bridge_node"

#: What the graph of one node holds: topic name -> its types.
Endpoints = dict[str, list[str]]


@dataclass(frozen=True)
class Watched:
    """One running node and the role its permissions come from."""

    role: policy.NodeRole
    namespace: str
    #: Whether the node reports rejected input on ``errors`` (granted to every role by ``role_rules``;
    #: the client logs its rejections instead, so its grant is the one ``errors`` grant not checked
    #: as used).
    reports: bool = True

    @property
    def prefix(self) -> str:
        """Full-name prefix of this node's prophec topics (``/prophec/`` in the root namespace)."""
        return topics.resolve(topics.NAMESPACE, self.namespace) + "/"

    def prophec(self, endpoints: Endpoints) -> set[str]:
        """The prophec topics among ``endpoints`` (rclpy's own, ``/rosout``, ``/parameter_events``,
        ``transition_event``, are outside ``/prophec``)."""
        return {name for name in endpoints if name.startswith(self.prefix)}


def _graph(probe: Probe, node: Watched) -> tuple[Endpoints, Endpoints]:
    """The node's publishers and subscriptions as the probe's graph shows them (empty while unknown)."""
    args = (node.role.node_name, node.namespace)
    try:
        publishers = probe.node.get_publisher_names_and_types_by_node(*args)
        subscriptions = probe.node.get_subscriber_names_and_types_by_node(*args)
    except RuntimeError:  # rclpy's NodeNameNonExistentError (an RCLError) until discovery knows the node
        return {}, {}
    return dict(publishers), dict(subscriptions)


def _shared_names(probe: Probe, nodes: list[Watched]) -> list[str]:
    """The watched nodes whose name and namespace more than one node of the graph has: rmw's by-node
    queries answer with one of them (a stale in-process node of an earlier test would be read instead)."""
    listed = probe.node.get_node_names_and_namespaces()
    return [f"{node.namespace.rstrip('/')}/{node.role.node_name}: {listed.count((node.role.node_name, node.namespace))} "
            "nodes of this name in the graph" for node in nodes
            if listed.count((node.role.node_name, node.namespace)) > 1]


def _not_granted(used: set[str], grant: tuple[str, ...]) -> list[str]:
    """The topics in ``used`` that no expression of the DDS grant (``rt/...``) matches."""
    return sorted(name for name in used
                  if not any(matches(expression, f"{policy.TOPIC_PREFIX}{name}") for expression in grant))


def _unused(granted: tuple[topics.TopicSpec, ...], namespace: str, used: set[str]) -> list[str]:
    """The role's topics (``map/*`` a pattern) that match none of the topics the node uses."""
    return sorted(name for name in (t.resolved(namespace) for t in granted)
                  if not any(matches(name, topic) for topic in used))


def _drift(probe: Probe, node: Watched) -> list[str]:
    """Everything in which ``node``'s graph and its role disagree (empty: they agree)."""
    publishers, subscriptions = _graph(probe, node)
    published, subscribed = node.prophec(publishers), node.prophec(subscriptions)
    rules = policy.role_rules(node.role, node.namespace)
    problems = [f"{node.role.name} publishes {t} without a grant" for t in _not_granted(published, rules.publish)]
    problems += [f"{node.role.name} subscribes {t} without a grant"
                 for t in _not_granted(subscribed, rules.subscribe)]
    problems += [f"{node.role.name} is granted to publish {t} and does not"
                 for t in _unused((*node.role.publishes, *((topics.ERRORS,) if node.reports else ())),
                                  node.namespace, published)]
    problems += [f"{node.role.name} is granted to subscribe {t} and does not"
                 for t in _unused(node.role.subscribes, node.namespace, subscribed)]
    transition_event = topics.resolve(f"{node.role.node_name}/{policy.LIFECYCLE_TOPIC}", node.namespace)
    if (transition_event in publishers) != node.role.lifecycle:
        problems.append(f"{node.role.name}: role lifecycle={node.role.lifecycle}, node publishes "
                        f"{transition_event}: {transition_event in publishers}")
    return problems


def _wait_all(probe: Probe, check: Callable[[], list[str]]) -> list[str]:
    """``check()`` once it comes back empty (spinning at most ``STARTUP_TIMEOUT_S``), else its last
    answer: the graph fills in as discovery learns each endpoint, so a missing endpoint is only a
    finding once the wait for it has run out."""
    found = probe.spin_until(lambda: not check(), STARTUP_TIMEOUT_S)
    return [] if found else check()


def _graph_report(probe: Probe, floor_topics: list[str]) -> str:
    """What the probe's graph holds for each floor topic and which nodes it knows (for a failure)."""
    lines = [f"nodes: {sorted(probe.node.get_node_names_and_namespaces_with_enclaves())}"]
    for name in floor_topics:
        readers = probe.node.get_subscriptions_info_by_topic(name)
        lines.append(f"{name} readers: " + ", ".join(f"{i.node_namespace}/{i.node_name} gid="
                                                     f"{bytes(i.endpoint_gid).hex()}" for i in readers))
    return "\n".join(lines) + "\n"


@pytest.mark.ros
def test_every_role_grants_exactly_the_topics_its_node_uses(group: ProcessGroup, tmp_path: Path) -> None:
    from prophec_msgs_py.spark_dsg_convert import save_dsg, to_spark_dsg
    from prophec_sim.nodes.search_client import CLIENT_NODE, SearchFollower, build_parser, request_from_args
    from prophec_sim.world.building_generator import generate_preset

    house = generate_preset(BUILDING, BUILDING_SEED)
    assert len(house.floors()) > 1, "the building must have several floors: map/* is checked"
    graph_file = tmp_path / "building.json"
    save_dsg(to_spark_dsg(house.graph, house.id), graph_file)
    roles = {r.node_name: r for r in policy.NODE_ROLES.values()}
    watched = [Watched(roles[spec], topics.ROOT_NAMESPACE)
               for spec in (topics.SIM_NODE, topics.PLANNER_NODE, topics.EXECUTOR_NODE)]
    watched.append(Watched(roles[topics.DSG_BRIDGE_NODE], BRIDGE_NAMESPACE))
    watched.append(Watched(roles[CLIENT_NODE], CLIENT_NAMESPACE, reports=False))
    probe = Probe("probe_policy")
    request, namespace = request_from_args(build_parser().parse_args(
        ["--target", CLIENT_TARGET, "--namespace", CLIENT_NAMESPACE]))
    client = SearchFollower(request, namespace)
    try:
        group.start_suite(params={topics.SIM_NODE: {"building": BUILDING, "building_seed": BUILDING_SEED},
                                  topics.EXECUTOR_NODE: {"speed_mps": 0.0}})
        group.start(BRIDGE, "bridge", namespace=BRIDGE_NAMESPACE, params={"dsg_file": str(graph_file)})
        # Active: the three lifecycle nodes read requests and the planner's goal writer is up.
        assert probe.wait_for_suite(ROOT_SUITE_SIZE, STARTUP_TIMEOUT_S), group.logs()
        floor_maps = {topics.floor_map_topic(f).resolved() for f in house.floors()}

        def announced() -> set[str]:
            """The floors whose MapInfo the sim published (as this probe received them)."""
            return {i.floor.floor_id for i in probe.of(topics.MAP_INFO, messages.MapInfo) if i.floor is not None}

        # The event that creates the floor subscriptions: the sim's announcements (latched, so the
        # planner and executor receive them as this probe does; each then logs "following floor map").
        assert probe.spin_until(lambda: announced() >= set(house.floors()), STARTUP_TIMEOUT_S), group.logs()

        def floors_followed() -> list[str]:
            """The floor maps the sim publishes that the planner or executor does not read yet (they
            subscribe to a floor once its MapInfo arrives)."""
            missing = _shared_names(probe, watched)
            for node in watched[1:3]:
                _, subscriptions = _graph(probe, node)
                missing += [f"{node.role.name}: {t}" for t in sorted(floor_maps - set(subscriptions))]
            return missing

        unread = _wait_all(probe, floors_followed)
        assert not unread, "\n".join(unread) + "\n" + _graph_report(probe, sorted(floor_maps)) + group.logs()
        problems = _wait_all(probe, lambda: _shared_names(probe, watched)
                             + [p for node in watched for p in _drift(probe, node)])
        assert not problems, "\n".join(problems) + "\n" + group.logs()
        assert all(node.running for node in group.nodes), group.logs()
    finally:
        client.close()
        probe.close()

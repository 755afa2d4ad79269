"""What each prophec node may publish and subscribe to, as SROS2 permissions and governance documents.

One table, ``NODE_ROLES``, says which ``prophec_msgs_py.topics`` each node publishes and subscribes
to (it follows each ``TopicSpec``'s doc: the sim publishes maps, map_info, scene graphs and
observations (the dsg_bridge the same, but it follows neither cancels nor statuses and is no
lifecycle node); the planner goals and statuses; the executor arrivals, acks, paths and poses; a
client only requests and cancels; the sim, planner and executor also cancel an episode they cannot
serve, ``adapter.CancelWatch.send``). Every node may also publish ``errors`` and what rclpy itself
creates for a node: ``/rosout``, ``/parameter_events``, the parameter and type-description services
(a lifecycle node also its lifecycle services and ``transition_event``), ``/clock`` for sim time, and
the rmw's ``ros_discovery_info``. Names follow SROS2's mapping to DDS topics: ``rt`` + topic,
``rq`` + service + ``Request``, ``rr`` + service + ``Reply``, resolved under the node's namespace, so a
suite run under ``/robot1`` gets ``rt/robot1/prophec/...``.

The documents have the structure of sros2's ``permissions.xsl`` output and ``governance.xml``
default (authenticate, access control, encrypt), so DDS Security reads them unchanged.
"""

from __future__ import annotations

import xml.etree.ElementTree as ET
from dataclasses import dataclass
from datetime import datetime

from prophec_msgs_py import topics
from prophec_msgs_py.security.errors import KeystoreError
from prophec_msgs_py.topics import TopicSpec

#: DDS topic-name prefixes SROS2 uses for ROS topics, service requests and service replies.
TOPIC_PREFIX = "rt"
REQUEST_PREFIX = "rq"
REPLY_PREFIX = "rr"
REQUEST_SUFFIX = "Request"
REPLY_SUFFIX = "Reply"

#: The rmw_fastrtps graph topic (a plain DDS topic: no ``rt`` prefix).
ROS_DISCOVERY_INFO = "ros_discovery_info"
ROSOUT = "/rosout"
PARAMETER_EVENTS = "/parameter_events"
CLOCK = "/clock"
#: Services every rclpy node serves, under its own name (``~/<service>``).
PARAMETER_SERVICES = (
    "describe_parameters", "get_parameter_types", "get_parameters", "list_parameters",
    "set_parameters", "set_parameters_atomically",
)
TYPE_DESCRIPTION_SERVICE = "get_type_description"
#: What ``rclpy.lifecycle.LifecycleNode`` adds under the node's name.
LIFECYCLE_SERVICES = (
    "change_state", "get_available_states", "get_available_transitions", "get_state", "get_transition_graph",
)
LIFECYCLE_TOPIC = "transition_event"

#: All floors' map topics (``prophec/map/<floor_id>``; floors are known only at run time).
FLOOR_MAPS = topics.floor_map_topic("*")

#: sros2's default (``ros2 security create_enclave``) grant: everything, before a policy narrows it.
WILDCARD_PUBLISH = (
    "rq/*/_action/cancel_goalRequest", "rq/*/_action/get_resultRequest", "rq/*/_action/send_goalRequest",
    "rq/*Request", "rr/*/_action/cancel_goalReply", "rr/*/_action/get_resultReply",
    "rr/*/_action/send_goalReply", "rr/*Reply", "rt/*", "rt/*/_action/feedback", "rt/*/_action/status",
)
WILDCARD_SUBSCRIBE = WILDCARD_PUBLISH

#: The DDS Security documents' schema locations (what sros2 writes).
PERMISSIONS_SCHEMA = "http://www.omg.org/spec/DDS-SECURITY/20170901/omg_shared_ca_permissions.xsd"
GOVERNANCE_SCHEMA = "http://www.omg.org/spec/DDS-SECURITY/20170901/omg_shared_ca_governance.xsd"
XSI = "http://www.w3.org/2001/XMLSchema-instance"


@dataclass(frozen=True)
class NodeRole:
    """One kind of prophec node: its default node name and the prophec topics it uses."""

    name: str
    node_name: str
    publishes: tuple[TopicSpec, ...]
    subscribes: tuple[TopicSpec, ...]
    lifecycle: bool = True
    doc: str = ""


_SIM_PUBLISHES = (topics.MAP, FLOOR_MAPS, topics.MAP_INFO, topics.SCENE_GRAPH, topics.OBSERVATION)
_SIM_SUBSCRIBES = (topics.SEARCH_REQUEST, topics.CANCEL_REQUEST, topics.ARRIVAL, topics.SNAPSHOT_REQUEST,
                   topics.EPISODE_STATUS, topics.LEAF_GOAL)
#: The bridge serves requests, arrivals and snapshots and honours cancels like the sim, but sends no
#: cancels (its ``CancelWatch`` has no writer) and follows no episode statuses (no ``EpisodeEnds``).
_BRIDGE_SUBSCRIBES = (topics.SEARCH_REQUEST, topics.CANCEL_REQUEST, topics.ARRIVAL, topics.SNAPSHOT_REQUEST)

#: Role name -> what the node of that role publishes and subscribes to (``errors`` and the rclpy
#: topics and services are added to every role by ``role_rules``).
NODE_ROLES: dict[str, NodeRole] = {
    role.name: role for role in (
        NodeRole("sim", topics.SIM_NODE, (*_SIM_PUBLISHES, topics.CANCEL_REQUEST), _SIM_SUBSCRIBES,
                 doc="the household simulator: the world's maps, scene graphs and observations"),
        NodeRole("dsg_bridge", topics.DSG_BRIDGE_NODE, _SIM_PUBLISHES, _BRIDGE_SUBSCRIBES, lifecycle=False,
                 doc="the Hydra scene-graph bridge: stands in for the sim (a plain node; it sends no cancels)"),
        NodeRole("planner", topics.PLANNER_NODE,
                 (topics.LEAF_GOAL, topics.GOAL_POSE, topics.EPISODE_STATUS, topics.SNAPSHOT_REQUEST,
                  topics.MARKERS_SCENE_GRAPH, topics.MARKERS_BELIEF, topics.CANCEL_REQUEST),
                 (topics.SEARCH_REQUEST, topics.CANCEL_REQUEST, topics.SCENE_GRAPH, topics.MAP, FLOOR_MAPS,
                  topics.MAP_INFO, topics.OBSERVATION, topics.ARRIVAL, topics.GOAL_ACK),
                 doc="the PROPHE-C planner: goals and episode statuses"),
        NodeRole("executor", topics.EXECUTOR_NODE,
                 (topics.ARRIVAL, topics.GOAL_ACK, topics.PATH, topics.ROBOT_POSE, topics.SNAPSHOT_REQUEST,
                  topics.CANCEL_REQUEST),
                 (topics.SEARCH_REQUEST, topics.CANCEL_REQUEST, topics.MAP, FLOOR_MAPS, topics.MAP_INFO,
                  topics.SCENE_GRAPH, topics.LEAF_GOAL, topics.OBSERVATION, topics.EPISODE_STATUS),
                 doc="the navigation executor: arrivals, acks, paths and poses"),
        NodeRole("client", "prophec_search", topics.USER_TOPICS,
                 (topics.EPISODE_STATUS, topics.LEAF_GOAL, topics.OBSERVATION, topics.ERRORS),
                 lifecycle=False, doc="a search client: only requests and cancels"),
    )
}


def role(name: str) -> NodeRole:
    """The role ``name``; ``KeystoreError`` naming the known roles otherwise."""
    try:
        return NODE_ROLES[name]
    except KeyError:
        raise KeystoreError(f"unknown node role {name!r}; known: {', '.join(sorted(NODE_ROLES))}") from None


@dataclass(frozen=True)
class Rules:
    """One grant's allowed DDS topic names (sorted, unique)."""

    publish: tuple[str, ...]
    subscribe: tuple[str, ...]
    ros_discovery: bool = True


def _node_fqn(namespace: str, node_name: str) -> str:
    return topics.resolve(node_name, namespace)


def _rt(name: str) -> str:
    return f"{TOPIC_PREFIX}{name}"


def role_rules(node_role: NodeRole, namespace: str = topics.ROOT_NAMESPACE, node_name: str | None = None) -> Rules:
    """The DDS topics a node of ``node_role`` named ``node_name`` (default: the role's) under
    ``namespace`` publishes and subscribes to, rclpy's own included."""
    namespace = topics.validate_namespace(namespace)
    name = node_role.node_name if node_name is None else node_name
    if "/" in name or topics.validate_namespace(f"/{name}") == topics.ROOT_NAMESPACE:
        raise KeystoreError(f"node name {name!r}: must be one ROS name token such as planner")
    fqn = _node_fqn(namespace, name)
    publish = {_rt(t.resolved(namespace)) for t in (*node_role.publishes, topics.ERRORS)}
    subscribe = {_rt(t.resolved(namespace)) for t in node_role.subscribes}
    publish |= {_rt(ROSOUT), _rt(PARAMETER_EVENTS)}
    subscribe |= {_rt(PARAMETER_EVENTS), _rt(CLOCK)}
    services: tuple[str, ...] = (*PARAMETER_SERVICES, TYPE_DESCRIPTION_SERVICE)
    if node_role.lifecycle:
        services += LIFECYCLE_SERVICES
        publish.add(_rt(f"{fqn}/{LIFECYCLE_TOPIC}"))
    for service in services:  # the node replies: it reads requests and writes replies
        publish.add(f"{REPLY_PREFIX}{fqn}/{service}{REPLY_SUFFIX}")
        subscribe.add(f"{REQUEST_PREFIX}{fqn}/{service}{REQUEST_SUFFIX}")
    return Rules(tuple(sorted(publish)), tuple(sorted(subscribe)))


def wildcard_rules() -> Rules:
    """sros2's default grant for a new enclave: every topic, service and action."""
    return Rules(WILDCARD_PUBLISH, WILDCARD_SUBSCRIBE)


def _sub(parent: ET.Element, tag: str, text: str | None = None, **attributes: str) -> ET.Element:
    element = ET.SubElement(parent, tag, attributes)
    if text is not None:
        element.text = text
    return element


def _domains(parent: ET.Element, domain_id: int) -> None:
    _sub(_sub(parent, "domains"), "id", str(domain_id))


def _criteria(parent: ET.Element, tag: str, names: tuple[str, ...]) -> None:
    if not names:  # an empty <topics/> makes the whole document malformed for DDS Security
        return
    container = _sub(_sub(parent, tag), "topics")
    for name in names:
        _sub(container, "topic", name)


def _xml(root: ET.Element) -> bytes:
    ET.indent(root, space="  ")
    document: bytes = ET.tostring(root, encoding="utf-8", xml_declaration=True)
    return document + b"\n"


def permissions_document(enclave: str, rules: Rules, not_before: datetime, not_after: datetime,
                         domain_id: int) -> bytes:
    """A DDS permissions document granting ``rules`` to the certificate ``CN=<enclave>``."""
    if not rules.publish and not rules.subscribe:
        raise KeystoreError(f"permissions of {enclave}: a grant with no topics at all")
    root = ET.Element("dds", {"xmlns:xsi": XSI, "xsi:noNamespaceSchemaLocation": PERMISSIONS_SCHEMA})
    grant = _sub(_sub(root, "permissions"), "grant", name=enclave)
    _sub(grant, "subject_name", f"CN={enclave}")
    validity = _sub(grant, "validity")
    _sub(validity, "not_before", not_before.isoformat())
    _sub(validity, "not_after", not_after.isoformat())
    allow = _sub(grant, "allow_rule")
    _domains(allow, domain_id)
    _criteria(allow, "publish", rules.publish)
    _criteria(allow, "subscribe", rules.subscribe)
    if rules.ros_discovery:
        discovery = _sub(grant, "allow_rule")
        _domains(discovery, domain_id)
        _criteria(discovery, "publish", (ROS_DISCOVERY_INFO,))
        _criteria(discovery, "subscribe", (ROS_DISCOVERY_INFO,))
    _sub(grant, "default", "DENY")
    return _xml(root)


#: Governance settings of every topic (sros2's default: authenticated, access-controlled, encrypted).
GOVERNANCE_DOMAIN_RULE = (
    ("allow_unauthenticated_participants", "false"),
    ("enable_join_access_control", "true"),
    ("discovery_protection_kind", "ENCRYPT"),
    ("liveliness_protection_kind", "ENCRYPT"),
    ("rtps_protection_kind", "SIGN"),
)
GOVERNANCE_TOPIC_RULE = (
    ("topic_expression", "*"),
    ("enable_discovery_protection", "true"),
    ("enable_liveliness_protection", "true"),
    ("enable_read_access_control", "true"),
    ("enable_write_access_control", "true"),
    ("metadata_protection_kind", "ENCRYPT"),
    ("data_protection_kind", "ENCRYPT"),
)


def governance_document(domain_id: int) -> bytes:
    """The domain governance: join only with a certificate of the CA, sign RTPS, encrypt every topic."""
    root = ET.Element("dds", {"xmlns:xsi": XSI, "xsi:noNamespaceSchemaLocation": GOVERNANCE_SCHEMA})
    rule = _sub(_sub(root, "domain_access_rules"), "domain_rule")
    _domains(rule, domain_id)
    for tag, text in GOVERNANCE_DOMAIN_RULE:
        _sub(rule, tag, text)
    topic_rule = _sub(_sub(rule, "topic_access_rules"), "topic_rule")
    for tag, text in GOVERNANCE_TOPIC_RULE:
        _sub(topic_rule, tag, text)
    return _xml(root)

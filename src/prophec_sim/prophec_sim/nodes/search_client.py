"""``prophec_search``: start one search on a running node suite and follow it to the end.

Why a client: the suite's request subscription is reliable + transient local, and ``ros2 topic pub``
defaults to volatile durability, which cannot match it (0 matches, an incompatible-QoS event). This
client publishes the ``SearchRequest`` with the topic's own QoS (``prophec_msgs_py.topics``), prints
one line per decision and observation as they happen, and on Ctrl-C (or its time limit) publishes a
``CancelRequest`` that every node honours, then waits for the planner's final status.

Before sending, it waits up to ``--discovery-timeout-s`` for every suite node (sim, planner,
executor, by name) to subscribe to the request; when one is missing it sends nothing (a latched
request only some nodes hear starts an episode nobody finishes) and exits 1 naming the missing nodes.

Exit codes: 0 found; 1 exhausted, failed, cancelled, no final status in time, or the suite not
complete within the discovery timeout; 2 bad input (an argument, or a request a node rejected).
"""

from __future__ import annotations

import argparse
import os
import signal
import sys
import time
import uuid
from collections.abc import Sequence
from dataclasses import fields
from typing import Any

from prophec_msgs_py import messages, topics
from prophec_msgs_py.cli_errors import (  # the exit codes every search tool shares, re-exported here
    CliParser,
    EXIT_BAD_INPUT,
    EXIT_FOUND,
    EXIT_NOT_FOUND,
    SEARCH_EXIT_CODES_EPILOG,
    bad_input_guard,
    search_exit_code,
)
from prophec_msgs_py.search import EpisodeState, Method, PlannerConfig, Scenario

from prophec_sim.episode.runner import DEFAULT_METHOD
from prophec_sim.processes.node_specs import SUITE_NODES

#: The suite was not complete within the discovery timeout (nothing was sent).
EXIT_NO_SUITE = EXIT_NOT_FOUND
#: Node name of the client (also the ``requester`` of its cancel requests).
CLIENT_NODE = "prophec_search"
#: Default time limit of one search (s): start-up of a just-launched suite, model loading, decisions.
DEFAULT_TIMEOUT_S = 600.0
#: How long the client waits for every suite node to subscribe to the request before giving up (s):
#: discovery takes 0.3-4 s on a loaded host, a node-graph query about 1.7 s more.
DEFAULT_DISCOVERY_TIMEOUT_S = 10.0
#: How long a cancelled search waits for the planner to confirm with a final status (s).
CANCEL_CONFIRM_TIMEOUT_S = 10.0
#: Spin granularity (s).
SPIN_STEP_S = 0.05
#: Node names of a complete suite (sim, planner, executor): each must subscribe to the request.
SUITE_NODE_NAMES: tuple[str, ...] = tuple(spec.node_name for spec in SUITE_NODES)


def build_parser() -> argparse.ArgumentParser:
    parser = CliParser(
        prog="prophec_search",
        description="Send a search request to a running prophec suite and follow the episode.",
        epilog=SEARCH_EXIT_CODES_EPILOG + " A request a node rejects (e.g. a repeated id) is bad input too.",
    )
    parser.add_argument("--target", required=True, help="object type to find, e.g. milk")
    parser.add_argument("--method", default=DEFAULT_METHOD.value, choices=[m.value for m in Method])
    parser.add_argument("--scenario", default=Scenario.PARTIALLY_OBSERVED.value, choices=[s.value for s in Scenario])
    parser.add_argument("--start-room", default=None, help="start room id (default: the sim's choice)")
    parser.add_argument("--namespace", default=topics.ROOT_NAMESPACE,
                        help="namespace of the suite, e.g. /robot1 (its topics are <namespace>/prophec/...)")
    parser.add_argument("--episode-id", default=None, help="episode id (default: search-<random hex>)")
    parser.add_argument("--secure", action="store_true",
                        help="sign the request and accept only verified messages (the suite's nodes run with "
                             "secure:=true; authentication only, messages are not encrypted)")
    parser.add_argument("--keystore", default="",
                        help="keystore folder for --secure (default: $ROS_SECURITY_KEYSTORE)")
    parser.add_argument("--enclave", default="",
                        help=f"this client's enclave for --secure (default: /prophec/{CLIENT_NODE})")
    parser.add_argument("--timeout-s", type=float, default=DEFAULT_TIMEOUT_S,
                        help=f"give up (and cancel) after this many seconds (default {DEFAULT_TIMEOUT_S:g})")
    parser.add_argument("--discovery-timeout-s", type=float, default=DEFAULT_DISCOVERY_TIMEOUT_S,
                        help="seconds to wait for every suite node (household_sim, planner, executor) to subscribe "
                             "to the request; exit 1 naming the missing ones, sending nothing "
                             f"(default {DEFAULT_DISCOVERY_TIMEOUT_S:g})")
    defaults = PlannerConfig()
    for f in fields(PlannerConfig):
        parser.add_argument(f"--{f.name.replace('_', '-')}", type=PlannerConfig.text_type(f.name),
                            default=getattr(defaults, f.name), help=f"planner parameter (default {getattr(defaults, f.name)})")
    return parser


def request_from_args(args: argparse.Namespace) -> tuple[messages.SearchRequest, str]:
    """The validated request and namespace; ``ValueError`` naming the bad argument."""
    namespace = topics.validate_namespace(args.namespace)
    for name in ("timeout_s", "discovery_timeout_s"):
        value = getattr(args, name)
        if not value > 0 or value == float("inf"):
            raise ValueError(f"--{name.replace('_', '-')}: {value} must be a finite number > 0")
    config = PlannerConfig(**{f.name: getattr(args, f.name) for f in fields(PlannerConfig)})
    request = messages.SearchRequest(
        episode_id=args.episode_id or f"search-{uuid.uuid4().hex[:8]}", target=args.target,
        method=Method(args.method), scenario=Scenario(args.scenario), start_room=args.start_room or None,
        planner=config,
    )
    try:
        messages.decode(messages.encode(request), messages.SearchRequest)  # the contract's own checks
    except messages.MessageError as exc:
        raise ValueError(f"invalid request: {exc}") from None
    return request, namespace


class SearchFollower:
    """A node (private context, no rclpy signal handlers) that sends one request and follows it."""

    def __init__(self, request: messages.SearchRequest, namespace: str, out: Any = sys.stdout,
                 security: Any = None) -> None:
        import rclpy
        from rclpy.context import Context
        from rclpy.executors import SingleThreadedExecutor
        from rclpy.signals import SignalHandlerOptions

        from prophec_msgs_py.ros.adapter import configure_security, make_publisher, make_subscription

        self.request = request
        self.out = out
        self.context = Context()
        rclpy.init(args=None, context=self.context, signal_handler_options=SignalHandlerOptions.NO)
        self.node = rclpy.create_node(CLIENT_NODE, namespace=namespace, context=self.context)
        self.executor = SingleThreadedExecutor(context=self.context)
        self.executor.add_node(self.node)
        if security is not None:  # a rejected message is logged (the client is not a reporting node)
            configure_security(self.node, security, lambda topic, error, _text: self.node.get_logger().warning(
                f"rejected message on {topic}: {error}"))
        self.request_pub = make_publisher(self.node, topics.SEARCH_REQUEST)
        self.cancel_pub = make_publisher(self.node, topics.CANCEL_REQUEST)
        self.status: messages.EpisodeStatus | None = None
        self.rejected = ""
        self._printed: set[tuple[str, int]] = set()
        deep = topics.EPISODE_HISTORY_DEPTH
        make_subscription(self.node, topics.EPISODE_STATUS, self._on_status, min_depth=deep)
        make_subscription(self.node, topics.LEAF_GOAL, self._on_goal, min_depth=deep)
        make_subscription(self.node, topics.OBSERVATION, self._on_observation, min_depth=deep)
        make_subscription(self.node, topics.ERRORS, self._on_error, min_depth=deep)

    def say(self, line: str) -> None:
        print(line, file=self.out, flush=True)

    def _decoded(self, msg: Any, kind: type) -> Any:
        try:
            item = messages.decode(msg.data, kind)
        except messages.MessageError:
            return None
        return item if getattr(item, "episode_id", None) == self.request.episode_id else None

    def _on_status(self, msg: Any) -> None:
        status = self._decoded(msg, messages.EpisodeStatus)
        if status is not None and (self.status is None or not self.status.state.terminal):
            self.status = status

    def _once(self, kind: str, index: int) -> bool:
        if (kind, index) in self._printed:
            return False
        self._printed.add((kind, index))
        return True

    def _on_goal(self, msg: Any) -> None:
        goal = self._decoded(msg, messages.LeafGoal)
        if goal is not None and self._once("goal", goal.decision_index):
            self.say(f"decision {goal.decision_index}: go to {goal.node_id} at ({goal.position[0]:.2f}, "
                     f"{goal.position[1]:.2f}) m, belief {goal.belief.get(goal.node_id, 0.0):.3f}, "
                     f"planned in {1e3 * goal.planning_time_s:.1f} ms")

    def _on_observation(self, msg: Any) -> None:
        obs = self._decoded(msg, messages.Observation)
        if obs is not None and self._once("observation", obs.decision_index):
            outcome = "FOUND" if obs.found else ("not here" if obs.reached else f"unreachable: {obs.reason}")
            self.say(f"observation {obs.decision_index}: {obs.node_reached} after {obs.path_length_m:.2f} m -> "
                     f"{outcome}")

    def _on_error(self, msg: Any) -> None:
        try:
            report = messages.decode(msg.data, messages.ErrorReport)
        except messages.MessageError:
            return
        if report.topic == topics.SEARCH_REQUEST.name and f"{self.request.episode_id!r}" in report.reason:
            self.rejected = self.rejected or f"{report.node} rejected the request: {report.reason}"

    def spin_until(self, done: Any, timeout_s: float, stop: Any = lambda: False) -> bool:
        end = time.monotonic() + timeout_s
        while time.monotonic() < end and not stop():
            if done():
                return True
            self.executor.spin_once(timeout_sec=SPIN_STEP_S)
        return bool(done())

    @property
    def request_topic(self) -> str:
        return topics.SEARCH_REQUEST.resolved(self.node.get_namespace())

    def missing_nodes(self) -> list[str]:
        """Suite nodes (by name, in this namespace) not subscribed to the request yet."""
        if self.request_pub.get_subscription_count() == 0:
            return list(SUITE_NODE_NAMES)  # nobody yet: no graph query needed
        present = {info.node_name for info in self.node.get_subscriptions_info_by_topic(self.request_topic)}
        return [name for name in SUITE_NODE_NAMES if name not in present]

    def send(self, discovery_timeout_s: float) -> list[str]:
        """Publish the request once every suite node subscribes to it; else send nothing and return the
        names of the nodes still missing after ``discovery_timeout_s``."""
        self.spin_until(lambda: not self.missing_nodes(), discovery_timeout_s)
        missing = self.missing_nodes()
        if missing:
            return missing
        from prophec_msgs_py.ros.adapter import string_msg

        self.request_pub.publish(string_msg(self.request))
        self.say(f"requested: {self.request.summary()}")
        return []

    def cancel(self, reason: str) -> None:
        from prophec_msgs_py.ros.adapter import string_msg

        cancel = messages.CancelRequest(episode_id=self.request.episode_id, requester=CLIENT_NODE, reason=reason)
        self.cancel_pub.publish(string_msg(cancel))
        self.say(f"cancelling episode {self.request.episode_id} ({reason})")

    def finished(self) -> bool:
        return bool(self.rejected) or (self.status is not None and self.status.state.terminal)

    def close(self) -> None:
        import rclpy

        self.executor.shutdown()
        self.node.destroy_node()
        rclpy.try_shutdown(context=self.context)


def security_from_args(args: argparse.Namespace) -> Any:
    """The client's ``SecurityConfig`` for ``--secure`` (None without it); ``ValueError`` naming a bad
    keystore or enclave, checked before anything is sent."""
    if not args.secure:
        if args.keystore or args.enclave:
            raise ValueError("--keystore and --enclave need --secure")
        return None
    from prophec_msgs_py.security.node_security import NodeSecurity, SecurityConfig

    config = SecurityConfig(secure=True, keystore=args.keystore, enclave=args.enclave)
    NodeSecurity.configure(config, CLIENT_NODE)  # loads and checks the key and keystore (KeystoreError)
    return config


def run(request: messages.SearchRequest, namespace: str, timeout_s: float, discovery_timeout_s: float,
        security: Any = None) -> int:
    interrupted: list[int] = []

    def on_signal(signum: int, _frame: Any) -> None:
        interrupted.append(signum)

    previous = {sig: signal.signal(sig, on_signal) for sig in (signal.SIGINT, signal.SIGTERM)}
    follower = SearchFollower(request, namespace, security=security)
    try:
        missing = follower.send(discovery_timeout_s)
        if missing:
            present = len(SUITE_NODE_NAMES) - len(missing)
            follower.say(f"error: {present} of {len(SUITE_NODE_NAMES)} suite nodes subscribe to {follower.request_topic} "
                         f"after {discovery_timeout_s:g} s (--discovery-timeout-s); missing: {', '.join(missing)}. "
                         f"Is the suite running in namespace {namespace} on ROS_DOMAIN_ID "
                         f"{os.environ.get('ROS_DOMAIN_ID', '0')}? Nothing was sent.")
            return EXIT_NO_SUITE
        done = follower.spin_until(follower.finished, timeout_s, stop=lambda: bool(interrupted))
        if not done:
            why = "interrupted" if interrupted else f"no final status within {timeout_s:g} s"
            follower.cancel(why)
            if not follower.spin_until(follower.finished, CANCEL_CONFIRM_TIMEOUT_S):
                follower.say(f"no confirmation of the cancel within {CANCEL_CONFIRM_TIMEOUT_S:g} s")
        if follower.rejected:
            follower.say(follower.rejected)
            follower.cancel("rejected")  # the nodes that accepted it must not wait for the others
            follower.spin_until(lambda: follower.status is not None and follower.status.state.terminal,
                                CANCEL_CONFIRM_TIMEOUT_S)
            return EXIT_BAD_INPUT
        status = follower.status
        if status is None or not status.state.terminal:
            follower.say(f"episode {request.episode_id}: no final status")
            return EXIT_NOT_FOUND
        follower.say(status.summary())
        return search_exit_code(status.state is EpisodeState.FOUND)
    finally:
        follower.close()
        for sig, handler in previous.items():
            signal.signal(sig, handler)


@bad_input_guard("prophec_search")
def main(argv: Sequence[str] | None = None) -> int:
    parser = build_parser()
    args = parser.parse_args(argv)  # argparse exits 2 on a malformed command line
    request, namespace = request_from_args(args)  # a ValueError here is bad input (exit 2)
    security = security_from_args(args)
    return run(request, namespace, args.timeout_s, args.discovery_timeout_s, security)


if __name__ == "__main__":
    sys.exit(main())

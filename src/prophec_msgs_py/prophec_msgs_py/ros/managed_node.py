"""Managed (lifecycle) nodes for the prophec suite: configure, activate, deactivate, cleanup, shutdown.

Why: nav2-style bring-up (a lifecycle manager configuring, then activating every node) needs the
standard ``lifecycle_msgs`` services; ``autostart`` (default true) keeps ``ros2 run`` alone working.

How a node uses it: its ``configure()`` reads parameters, loads what it needs and creates its
publishers, subscriptions and timers (what its constructor did before); ``on_activated()`` is
optional (the sim publishes its map there). While the node is not active, timer callbacks do not run
and incoming messages are kept (bounded, oldest dropped) and delivered in arrival order on
activation, so latched history received early is not lost. ``cleanup`` destroys every publisher,
subscription and timer ``configure`` made; a later ``configure`` builds them again (parameters keep
their values). Part of the package's ROS layer, beside ``ros.adapter``.

Stopping mid-episode: ``deactivate`` and ``shutdown`` of an active node, and SIGINT/SIGTERM of its
process (``adapter.run_node``), first call ``end_running_episode`` (the node ends the episode it
serves: the planner publishes FAILED, the sim and executor cancel it, naming the node and the
transition or signal), then wait up to ``STOP_FLUSH_S`` for every subscriber to acknowledge the
samples, so the end is delivered before the node goes quiet or away.
"""

from __future__ import annotations

import time
from collections import deque
from collections.abc import Callable
from typing import Any

from rcl_interfaces.msg import ParameterDescriptor, ParameterType
from rclpy.duration import Duration
from rclpy.impl.implementation_singleton import rclpy_implementation
from rclpy.lifecycle import LifecycleNode, LifecycleState, TransitionCallbackReturn

from prophec_msgs_py.ros.adapter import NodeConfigError, configure_security, takes_message_info
from prophec_msgs_py.topics import EPISODE_HISTORY_DEPTH

#: Parameter saying whether a node configures and activates itself at start.
AUTOSTART_PARAMETER = "autostart"
AUTOSTART_DEFAULT = True
#: Messages kept while a node is configured but not active (all subscriptions together).
INACTIVE_BUFFER_MESSAGES = 4 * EPISODE_HISTORY_DEPTH
#: Longest wait (s) for the subscribers to acknowledge the samples that end an episode when the node
#: stops serving it (deactivate, shutdown, a stop signal); a subscriber that never answers is not waited for.
STOP_FLUSH_S = 3.0


class ManagedNode(LifecycleNode):
    """A lifecycle node whose entities are made by ``configure()`` and gated by the active state."""

    def __init__(self, node_name: str, **kwargs: Any) -> None:
        self._configuring = False  # only entities made by configure() are tracked and gated
        self._autostarting = False  # a configure failure then ends the process, reported once by run_node
        super().__init__(node_name, **kwargs)
        self.active = False
        self.config_error = ""
        self._entities: list[tuple[str, Any]] = []
        self._held: deque[tuple[Callable[..., None], tuple[Any, ...]]] = deque(maxlen=INACTIVE_BUFFER_MESSAGES)
        self._guard_change_state_service()
        descriptor = ParameterDescriptor(
            name=AUTOSTART_PARAMETER, type=ParameterType.PARAMETER_BOOL, read_only=True,
            description="configure and activate at start (false: wait for lifecycle transitions)",
        )
        self.declare_parameter(AUTOSTART_PARAMETER, AUTOSTART_DEFAULT, descriptor)
        if self.get_parameter(AUTOSTART_PARAMETER).value:
            self._autostarting = True
            try:
                configured = self.trigger_configure()
            finally:
                self._autostarting = False
            if configured != TransitionCallbackReturn.SUCCESS:
                raise NodeConfigError(self.config_error or f"{node_name}: configure failed")
            self.trigger_activate()

    def _guard_change_state_service(self) -> None:
        """Answer a transition the current state does not have with success=false.

        Why: rclpy 7.1.6's change_state handler lets the state machine's ``RCLError`` escape into
        the executor, so ``ros2 lifecycle set planner activate`` on a finalized node killed it.
        """
        service = getattr(self, "_service_change_state", None)
        if service is None:
            return
        handler = service.callback

        def guarded(request: Any, response: Any) -> Any:
            try:
                return handler(request, response)
            except rclpy_implementation.RCLError as exc:
                self.get_logger().warning(f"transition {request.transition.id} refused: {exc}")
                response.success = False
                return response

        service.callback = guarded

    # -- what a node provides ---------------------------------------------------------------------

    def configure(self) -> None:
        """Read parameters, load resources, create publishers, subscriptions and timers."""
        raise NotImplementedError

    def on_activated(self) -> None:
        """Called once the node is active (after held messages are delivered)."""

    def end_running_episode(self, why: str) -> bool:
        """End the episode this node serves because it stops serving it (``why`` names the node and the
        transition or signal); True when there was one. The default serves none."""
        return False

    def stop_serving(self, transition: str) -> None:
        """An active node about to go inactive or away (``transition``: deactivate, shutdown, SIGINT,
        SIGTERM): end its running episode, then let the samples reach their subscribers."""
        if not self.active:
            return  # not serving: a deactivate already ended the episode
        if not self.end_running_episode(f"{self.get_name()} {transition}"):
            return
        deadline_s = time.monotonic() + STOP_FLUSH_S  # one wait for all the publishers together
        for kind, entity in self._entities:
            left_s = max(0.0, deadline_s - time.monotonic())
            if kind == "publisher" and not entity.wait_for_all_acked(Duration(seconds=left_s)):
                self.get_logger().warning(f"{entity.topic_name}: not every subscriber acknowledged the end of "
                                          f"the episode within {STOP_FLUSH_S:g} s")

    # -- entity tracking and gating ----------------------------------------------------------------

    def create_publisher(self, *args: Any, **kwargs: Any) -> Any:
        publisher = super().create_publisher(*args, **kwargs)
        if self._configuring:
            self._entities.append(("publisher", publisher))
        return publisher

    def create_subscription(self, msg_type: Any, topic: str, callback: Callable[..., None], *args: Any,
                            **kwargs: Any) -> Any:
        if not self._configuring:  # rclpy's own (the /clock of use_sim_time): never gated
            return super().create_subscription(msg_type, topic, callback, *args, **kwargs)

        def gated(msg: Any) -> None:
            if self.active:
                callback(msg)
            else:
                self._held.append((callback, (msg,)))

        def gated_with_info(msg: Any, msg_info: Any) -> None:
            if self.active:
                callback(msg, msg_info)  # type: ignore[call-arg]
            else:
                self._held.append((callback, (msg, msg_info)))

        wrapper = gated_with_info if takes_message_info(callback) else gated
        subscription = super().create_subscription(msg_type, topic, wrapper, *args, **kwargs)
        self._entities.append(("subscription", subscription))
        return subscription

    def create_timer(self, timer_period_sec: float, callback: Callable[[], None], *args: Any, **kwargs: Any) -> Any:
        if not self._configuring:
            return super().create_timer(timer_period_sec, callback, *args, **kwargs)
        timer = super().create_timer(timer_period_sec, lambda: callback() if self.active else None, *args, **kwargs)
        self._entities.append(("timer", timer))
        return timer

    def destroy_node(self) -> None:
        """Destroy the node's entities, then its lifecycle state machine, so the node leaves the ROS graph.

        Why: rclpy 7.1.5's ``LifecycleNode.destroy_node`` keeps the state machine, which holds the node
        handle: an in-process node (a test's, a composed one) would stay in the graph until the garbage
        collector finds it, and a later node of the same name in the same domain would share its name,
        so graph queries by node name could answer with the destroyed node's endpoints."""
        super().destroy_node()
        self._state_machine.destroy_when_not_in_use()

    def _destroy_entities(self) -> None:
        destroy = {"publisher": self.destroy_publisher, "subscription": self.destroy_subscription,
                   "timer": self.destroy_timer}
        for kind, entity in reversed(self._entities):
            destroy[kind](entity)
        self._entities.clear()
        self._held.clear()

    # -- transitions -----------------------------------------------------------------------------------

    def on_configure(self, state: LifecycleState) -> TransitionCallbackReturn:
        self._configuring = True
        try:
            configure_security(self)  # before configure(): its publishers and subscriptions sign and verify
            self.configure()
        except NodeConfigError as exc:
            self.config_error = str(exc)
            if not self._autostarting:  # a lifecycle manager's configure: the node lives on, so say why
                self.get_logger().error(f"configure failed: {exc}")
            self._destroy_entities()
            return TransitionCallbackReturn.FAILURE
        finally:
            self._configuring = False
        self.get_logger().info("configured")
        return TransitionCallbackReturn.SUCCESS

    def on_activate(self, state: LifecycleState) -> TransitionCallbackReturn:
        self.active = True
        while self._held:
            callback, received = self._held.popleft()
            callback(*received)
        self.on_activated()
        self.get_logger().info("active")
        return TransitionCallbackReturn.SUCCESS

    def on_deactivate(self, state: LifecycleState) -> TransitionCallbackReturn:
        self.stop_serving("deactivate")
        self.active = False
        self.get_logger().info("inactive: timers paused, incoming messages held")
        return TransitionCallbackReturn.SUCCESS

    def on_cleanup(self, state: LifecycleState) -> TransitionCallbackReturn:
        self.active = False
        self._destroy_entities()
        self.get_logger().info("cleaned up: publishers, subscriptions and timers destroyed")
        return TransitionCallbackReturn.SUCCESS

    def on_shutdown(self, state: LifecycleState) -> TransitionCallbackReturn:
        self.stop_serving("shutdown")
        self.active = False
        self._destroy_entities()
        return TransitionCallbackReturn.SUCCESS

    def on_error(self, state: LifecycleState) -> TransitionCallbackReturn:
        self.active = False
        self._destroy_entities()
        self.get_logger().error(f"error in a transition from {state.label}: entities destroyed")
        return TransitionCallbackReturn.SUCCESS

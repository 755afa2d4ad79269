"""Executor node: drives the robot to each leaf goal and reports the arrival.

For a ``LeafGoal`` it plans an A* path (``prophec_sim.world.navigation.plan_path``) on the floor plan
from /prophec/map, from the stand point of the robot's node (the last reached leaf, the start room
at first) to the goal's stand point, publishes the path, moves along it publishing the robot pose
at ``speed_mps`` (0 = arrive at once, for tests), then publishes an ``Arrival`` (reached or not,
path length). The sim turns arrivals into observations (it alone knows the ground truth).

Multi-floor buildings: the sim announces one MapInfo per floor (``MapInfo.floor``) and publishes each
floor's grid on ``map/<floor_id>``; the executor subscribes to each announced floor's topic, waits
until every floor of its episode's sim instance is announced and received (``MapBook.floors_for``),
then adds the floors' stairs/lift skeletons to its observed graph (``floor_maps.navigation_house``:
one ``House`` with ``floor_grids``) and drives ``world.building_navigation.plan_route``, the runner's
travel function, so each arrival's length is the runner's ``astar_m`` (metres driven plus the
stairs/lift costs). The drive follows the legs; a transition takes its cost in metres-equivalent at
``speed_mps`` and the pose jumps to the next floor's leg (poses and paths are plan-view x-y in
``map``). A goal that waits past ``goal_wait_s`` for a floor is dropped with a report naming the
missing floors; once the episode's goals have waited ``floor_wait_s`` for floor plans in all, the
executor cancels the episode naming the missing floors (the planner ends it FAILED). Deactivating or
stopping the executor mid-episode cancels the episode naming the transition or signal. A building
episode that preempts a drive continues from where the drive stopped, on that floor (``building_navigation.plan_route_from``); a drive stopped during a stairs/lift
transition counts as not yet on its way (it continues from the transition's start).

Floor plans: a grid is used only when a ``MapInfo`` of the episode's sim instance (the instance of its
first scene graph) announces its digest (``prophec_msgs_py.sim_identity``); a grid no MapInfo announces
is rejected and reported, and maps, graphs and observations of another house are rejected naming both
sims. Each goal it starts driving is acknowledged (``GoalAck``: length, expected time), so the planner
re-sends only on evidence of loss.

Which goals it executes: ``nodes.executor_admission`` (consistent with the request, the observations
and the observed graph; a goal of an episode whose request never reached the executor is dropped
after ``goal_wait_s`` naming the cause). Floor plans: ``nodes.executor_maps``. The drive's geometry:
``nodes.executor_drive``. Parameters: ``nodes.executor_config``. A restarted executor re-executes
the latched goal when it has no observation yet (the sim answers a repeated arrival idempotently).

Lossy links and restarts: an arrival that no observation answers within ``arrival_resend_s`` is
re-sent (the lost one may be the arrival or the observation; the sim answers a repeat with the
stored observation). A goal waiting for the graph version named by the previous observation asks
for a snapshot every ``graph_wait_s`` (a lost last delta shows no gap). On (re)start the executor
re-publishes an arrival for every observed decision it did not publish itself, so the arrival
history stays complete in the live executor's latched writer: that history is what a restarted
sim replays to rebuild its world.
"""

from __future__ import annotations

from prophec_msgs_py import messages, topics
from prophec_msgs_py.episode_ids import RequestLedger
from prophec_msgs_py.ros.graph_tracker import GraphTracker
from prophec_msgs_py.house import House
from prophec_msgs_py.ros.managed_node import ManagedNode
from prophec_msgs_py.ros.adapter import (
    Backlog,
    CancelWatch,
    EpisodeEnds,
    ErrorReporter,
    clock_s,
    declare_config,
    main_for,
    make_publisher,
    make_subscription,
    path_msg,
    pose_stamped,
    string_msg,
    yaw_between,
)
from prophec_msgs_py.scene_graph import Point
from prophec_msgs_py.sim_identity import MapBook
from prophec_msgs_py.unrequested_episodes import UnrequestedEpisodes, unrequested_reason
from prophec_sim.nodes.executor_admission import GoalAdmission, Pending
from prophec_sim.nodes.executor_config import TICK_PERIOD_S, ExecutorConfig
from prophec_sim.nodes.executor_drive import Drive, cumulative_m, drive_of_route, pose_along, stop_point
from prophec_sim.nodes.executor_maps import FloorPlans
from prophec_sim.world.building_navigation import plan_route, plan_route_from
from prophec_sim.world.navigation import plan_path


class ExecutorNode(GoalAdmission, FloorPlans, ManagedNode):
    """The executor node (see the module doc); its intake and floor plans are mixins."""

    def __init__(self) -> None:
        super().__init__(topics.EXECUTOR_NODE)

    def configure(self) -> None:
        """Parameters, resources, publishers, subscriptions and timers (lifecycle ``configure``)."""
        self.config: ExecutorConfig = declare_config(self, ExecutorConfig, self._apply_config)
        self.errors = ErrorReporter(self, topics.ERRORS)
        self.maps = MapBook()
        self.tracker = GraphTracker(self, self.errors, self.config.graph_wait_s, self._on_map_info,
                                    max_seq_gap=self.config.max_seq_gap)
        self.arrival_pub = make_publisher(self, topics.ARRIVAL)
        self.path_pub = make_publisher(self, topics.PATH)
        self.ack_pub = make_publisher(self, topics.GOAL_ACK)
        self.pose_pub = make_publisher(self, topics.ROBOT_POSE)
        make_subscription(self, topics.MAP, self._on_map)
        self.floor_subs: dict[str, object] = {}  # floor map topic -> subscription
        self.replacements: dict[str, tuple[messages.MapInfo, str]] = {}  # see executor_maps
        self.map_wait = ""  # what a goal waits for about the floor plans ('' = nothing)
        self.nav_house: House | None = None  # the building the next drive routes on
        make_subscription(self, topics.SEARCH_REQUEST, self._on_request)
        make_subscription(self, topics.SCENE_GRAPH, self.tracker.on_message)
        make_subscription(self, topics.OBSERVATION, self._on_observation)
        make_subscription(self, topics.LEAF_GOAL, self._on_goal)
        self.cancels = CancelWatch(self, self.errors, self._on_cancel)
        self.ends = EpisodeEnds(self, self.errors)
        self.ledger = RequestLedger()
        self.unrequested = UnrequestedEpisodes()
        self._unrequested_reported: set[str] = set()
        #: Where a preempting episode's first drive starts: (floor or None, point); None = its start
        #: room's stand point.
        self.start_point: tuple[str | None, Point] | None = None
        #: Where a drive stopped by a preemption or a cancel left the robot (floor or None, point).
        self.halted_at: tuple[str | None, Point] | None = None
        #: Since when (node clock s) a goal of the current episode waits for floor plans (None: it does not).
        self.floors_wanted_s: float | None = None
        self.request: messages.SearchRequest | None = None
        self.observations: dict[int, messages.Observation] = {}
        self.early_observations: Backlog[messages.Observation] = Backlog()
        self.arrived: dict[int, str] = {}  # decision -> goal node of the arrivals this process published
        self.sent: dict[int, tuple[messages.Arrival, float]] = {}  # decision -> arrival, last sent (node clock s)
        self.resent = 0
        self.pending: list[Pending] = []
        self.drive: Drive | None = None
        self.create_timer(TICK_PERIOD_S, self._tick)
        self.get_logger().info(f"executor ready (speed {self.config.speed_mps} m/s)")

    def _apply_config(self, config: ExecutorConfig) -> None:
        """A run-time parameter change: a drive in progress keeps its position and goes on at the new speed."""
        drive = self.drive
        if drive is not None and config.speed_mps != self.config.speed_mps and config.speed_mps > 0:
            travelled = drive.cumulative_m[-1] if self.config.speed_mps == 0 else (
                (clock_s(self) - drive.started_s) * self.config.speed_mps)
            drive.started_s = clock_s(self) - travelled / config.speed_mps
        self.config = config
        self.tracker.snapshot_wait_s = config.graph_wait_s
        self.tracker.max_seq_gap = config.max_seq_gap

    def _resend_unanswered(self) -> None:
        if self.request is not None and self.cancels.cancelled(self.request.episode_id) is not None:
            return
        now = clock_s(self)
        for index, (arrival, sent_s) in list(self.sent.items()):
            if index not in self.observations and now - sent_s > self.config.arrival_resend_s:
                self.resent += 1
                self.get_logger().warning(
                    f"no observation for decision {index} within {self.config.arrival_resend_s} s: re-sending the "
                    f"arrival at {arrival.node_id} (re-send {self.resent})"
                )
                self._publish_arrival(arrival)

    def _tick(self) -> None:
        self._report_unclaimed_maps()
        self._resend_unanswered()
        if self.drive is not None:
            self._advance()
            return
        still_waiting = []
        for pending in self.pending:
            if self.cancels.cancelled(pending.goal.episode_id) is not None:
                continue  # its episode was cancelled (by a floor wait just now, or by anyone)
            verdict = self._judge(pending)
            if verdict == "wait" and self._floors_overdue(pending):
                still_waiting = [p for p in still_waiting if p.goal.episode_id != pending.goal.episode_id]
                continue
            if verdict == "wait":
                if clock_s(self) - pending.received_s > self.config.goal_wait_s:
                    self._drop_overdue(pending)
                else:
                    still_waiting.append(pending)
            elif verdict == "go" and self.drive is None:
                self._start(pending.goal)
            elif verdict == "go":
                still_waiting.append(pending)
        self.pending = still_waiting

    def _floors_overdue(self, pending: Pending) -> bool:
        """Whether a goal of the current episode has waited ``floor_wait_s`` for a building's floor plans
        (``map_wait`` names them): then the episode is cancelled in the executor's name, naming the
        missing floors, so the planner ends it FAILED instead of re-sending the goal. Why a wait of its
        own, counted from the episode's first goal that waited: the planner re-sends the goal every
        ``goal_resend_s``, so a per-goal wait would start again with every re-send."""
        request = self.request
        if not self.map_wait or request is None or pending.goal.episode_id != request.episode_id:
            return False
        now = clock_s(self)
        if self.floors_wanted_s is None:
            self.floors_wanted_s = now
        if now - self.floors_wanted_s <= self.config.floor_wait_s:
            return False
        reason = (f"goal {pending.goal.decision_index} ({pending.goal.node_id}) waited {self.config.floor_wait_s:g} s "
                  f"(floor_wait_s) for the {self.map_wait}")
        self.errors.report(topics.LEAF_GOAL.name, reason, pending.text)
        self.cancels.send(request.episode_id, f"{topics.EXECUTOR_NODE} cannot drive: {reason}")
        self.floors_wanted_s = None
        return True

    def end_running_episode(self, why: str) -> bool:
        """The executor stops serving (deactivate, shutdown, a stop signal): its running episode is
        cancelled in its name (the drive stops where it is; the planner ends the episode FAILED)."""
        request = self.request
        if request is None or self.ends.ended(request.episode_id) or self.cancels.cancelled(
                request.episode_id) is not None or any(o.found for o in self.observations.values()):
            return False
        self.cancels.send(request.episode_id, f"{why} during the episode: the executor stopped serving it")
        return True

    def _drop_overdue(self, pending: Pending) -> None:
        """Report a goal that waited ``goal_wait_s`` in vain: for the request of an episode this executor
        never received (the cause, once per episode), or for the request, map or graph update it needs."""
        goal = pending.goal
        dropped = f"goal {goal.decision_index} ({goal.node_id}) of episode {goal.episode_id!r} dropped"
        if not self.unrequested.was_requested(goal.episode_id):
            if goal.episode_id in self._unrequested_reported:
                self.get_logger().warning(f"{dropped}: its request never reached the executor")
                return
            self._unrequested_reported.add(goal.episode_id)
            reason = unrequested_reason(goal.episode_id, "executor", heard_by="planner")
            self.get_logger().error(f"{dropped}: {reason}")
            self.errors.report(topics.LEAF_GOAL.name, f"{dropped}: {reason}", pending.text)
            return
        lacking = f" (waiting for {self.map_wait})" if self.map_wait else ""
        self.errors.report(
            topics.LEAF_GOAL.name,
            f"goal {goal.decision_index} ({goal.node_id}) dropped: "
            f"its request, map or graph update did not arrive within {self.config.goal_wait_s} s" + lacking,
            pending.text,
        )

    def _robot_node(self) -> str:
        """The last reached leaf, else the start room (how the episode runner places the robot)."""
        assert self.request is not None and self.tracker.graph is not None
        for index in sorted(self.observations, reverse=True):
            if self.observations[index].reached:
                return self.observations[index].node_reached
        return messages.start_room_of(self.request, self.tracker.graph)

    def _start(self, goal: messages.LeafGoal) -> None:
        graph = self.tracker.graph
        assert graph is not None and self.grid is not None
        try:
            robot_node = self._robot_node()
            start = graph.node(robot_node).stand_point
            stopped = self.start_point if goal.decision_index == 0 else None
            if stopped is not None:
                start = stopped[1]  # a preempting episode starts where the robot stopped
        except ValueError as exc:
            self._arrive(goal, reached=False, length_m=0.0, reason=f"robot position unknown: {exc}")
            return
        if self.nav_house is not None:  # a building: the runner's route across floors
            if stopped is not None and stopped[0] is not None:
                route = plan_route_from(self.nav_house, (stopped[0], start), goal.node_id)
            else:
                route = plan_route(self.nav_house, robot_node, goal.node_id)
            ok, reason, points, length_m = route.ok, route.reason, route.points, route.cost_m
        else:
            result = plan_path(self.grid, start, graph.node(goal.node_id).stand_point)
            ok, reason, points, length_m = result.ok, result.reason, result.points, result.length_m
            route = None
        stamp = self.get_clock().now().to_msg()
        if not ok:
            self.get_logger().warning(f"decision {goal.decision_index}: {goal.node_id} unreachable: {reason}")
            self._arrive(goal, reached=False, length_m=0.0, reason=f"unreachable: {reason}")
            return
        self.path_pub.publish(path_msg(points, stamp))
        self.floors_wanted_s = None  # the floor plans came: a later wait for them counts afresh
        speed = self.config.speed_mps
        self.ack_pub.publish(string_msg(messages.GoalAck(
            episode_id=goal.episode_id, decision_index=goal.decision_index, node_id=goal.node_id,
            path_length_m=float(length_m), expected_s=float(length_m) / speed if speed > 0 else 0.0)))
        self.drive = (drive_of_route(goal, route, clock_s(self)) if route is not None
                      else Drive(goal, points, cumulative_m(points), length_m, clock_s(self), (None,) * len(points)))
        self._advance()

    def _advance(self) -> None:
        drive = self.drive
        assert drive is not None
        if self.config.speed_mps == 0.0:
            travelled = drive.cumulative_m[-1]
        else:
            travelled = (clock_s(self) - drive.started_s) * self.config.speed_mps
        stamp = self.get_clock().now().to_msg()
        if travelled >= drive.cumulative_m[-1]:
            end = drive.points[-1]
            before = drive.points[-2] if len(drive.points) > 1 else end
            self.pose_pub.publish(pose_stamped(end, yaw_between(before, end), stamp))
            self.drive = None
            self._arrive(drive.goal, reached=True, length_m=drive.length_m, reason="")
            return
        here, yaw = self._pose_on(drive, travelled)
        self.pose_pub.publish(pose_stamped(here, yaw, stamp))

    def _travelled_m(self, drive: Drive, travelled: float | None = None) -> float:
        """Metres(-equivalent) along the drive ``travelled`` (default: now), at most its length."""
        if travelled is None:
            travelled = drive.cumulative_m[-1] if self.config.speed_mps == 0.0 else (
                (clock_s(self) - drive.started_s) * self.config.speed_mps)
        return min(float(travelled), float(drive.cumulative_m[-1]))

    def _stop_point(self, drive: Drive) -> tuple[str | None, Point]:
        """Floor and point where the drive stops now (``stop_point``)."""
        return stop_point(drive, self._travelled_m(drive))

    def _pose_on(self, drive: Drive, travelled: float | None = None) -> tuple[Point, float]:
        """Position and heading ``travelled`` metres along the drive's path (default: now)."""
        return pose_along(drive, self._travelled_m(drive, travelled))

    def _arrive(self, goal: messages.LeafGoal, reached: bool, length_m: float, reason: str) -> None:
        arrival = messages.Arrival(
            episode_id=goal.episode_id,
            decision_index=goal.decision_index,
            node_id=goal.node_id,
            path_length_m=float(length_m),
            reached=reached,
            reason=reason,
        )
        self.arrived[goal.decision_index] = goal.node_id
        self._publish_arrival(arrival)
        self.get_logger().info(
            f"decision {goal.decision_index}: {'arrived at' if reached else 'could not reach'} {goal.node_id} "
            f"({length_m:.2f} m){'' if reached else ': ' + reason}"
        )

    def _publish_arrival(self, arrival: messages.Arrival) -> None:
        self.sent[arrival.decision_index] = (arrival, clock_s(self))
        self.arrival_pub.publish(string_msg(arrival))


def main() -> None:
    main_for(ExecutorNode)


if __name__ == "__main__":
    main()

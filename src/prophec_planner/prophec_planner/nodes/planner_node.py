"""Planner node: turns the observed scene graph into leaf goals, one decision at a time.

State is rebuilt entirely from latched topics (search request, scene-graph snapshot + deltas, all
observations of the episode), so a restarted planner continues where the old one stopped and, as
decisions are seeded by (seed, decision_index), re-decides exactly what the old one decided.

The node is split by concern, as nav2 splits a server from its plugins: this module owns the ROS
surface (parameters, publishers, subscriptions, the decision loop) and ``main``;
``nodes.admission`` decides which requests and observations count (and ends episodes whose request
never came), ``nodes.decision_worker`` runs decisions in a worker thread, ``nodes.reporting``
publishes statuses, ``nodes.config`` holds the parameters.

Per decision ``k`` (mirrors ``prophec_sim.episode.runner.run_episode``):
  tried = goal nodes of observations 0..k-1 (reached or not), robot_node = last reached goal (the
  start room at first); once the graph contains the update named by observation k-1's
  ``graph_seq``, ``make_planner(...).decide(SearchState(graph, robot_node, target, tried, k, maps))``
  with the floor plans the episode's sim announced (``nodes.map_intake``; None when it announced none);
  publish ``LeafGoal`` + ``goal_pose`` + belief markers and status SEARCHING.

Link model: ``link_model_file`` when set (it always wins); else per episode the one rule
``prophec_planner.link_model_choice.choose_link_model`` applied to the episode's first graph and
its house id, the rule the episode runner, the evaluation and bag verification use: a building's
own tables, the model fitted on the tuning split for a data-set house (the household tables with
``household_tables``), the household tables otherwise.

Terminal states: FOUND (an observation found the target), EXHAUSTED (``NoCandidateLeaves``; an
unreachable goal is only marked tried, as in the runner), FAILED (a ``CancelRequest``, from a user or
from the sim or executor ending an episode they cannot serve: a refused start room, a floor plan that
never came, a node deactivated or stopped; the planner's own deactivate, shutdown or stop signal;
``max_decisions``
reached; the scene-graph history changed under the episode, e.g. a sim restarted with other house
parameters; no new observation or goal for ``decision_timeout_s``, so an episode never hangs; or
a request that reached the sim but not the planner: the sim's graph of the episode came, its request
did not within ``request_wait_s``).

Budget: decisions run in a worker thread within ``max_planning_s`` (PROPHE-C samples completions
anytime, ``prophec_planner.decision.PlanningBudget``), so requests, cancels and timeouts are served
while one runs; a decision of a cancelled or preempted episode stops after its current completion.
Language models never load inside the budget: the ``preload_priors`` ones (default: the default
request's) when the node configures, any other before its first decision's planning clock starts.
Each goal's ``first_actions`` hold one entry per completion used (``Decision.completions``), the count
``prophec_bag verify`` replays a budget-cut decision with.

Silence: a request is acknowledged at once (REQUESTED); after ``WAITING_REPORT_S`` without the first
scene graph, or with a goal no executor node subscribes to, a status says what the planner waits for;
after ``first_graph_timeout_s`` of silence on the scene-graph topic without the episode's first graph
the episode is FAILED (is a sim running?). Silence counts from the request or from the last scene-graph
message the node took, whichever is later: a planner still digesting a backlog of other episodes'
snapshots (its episode's graph queued behind them) is not waiting for a sim (``decision_timeout_s``
still bounds the wait).

Lossy links: the current goal is re-sent on evidence of loss: no executor acknowledgement within
``goal_resend_s``, or no observation within the acknowledged drive time plus ``goal_resend_s`` (the
executor ignores a goal it already executed), and a missing graph version (named by the last
observation's ``graph_seq``) is asked for with a snapshot request every ``graph_wait_s``.
"""

from __future__ import annotations

import sqlite3
import traceback

from prophec_msgs_py.episode_ids import RequestLedger
from prophec_msgs_py.episode_record import EpisodeRecord
from prophec_msgs_py.ros.graph_tracker import GraphTracker
from prophec_msgs_py.household_tables import default_link_model
from prophec_msgs_py.link_model import LinkModel
from prophec_msgs_py.ros.managed_node import ManagedNode
from prophec_msgs_py.ros.adapter import (
    Backlog,
    CancelWatch,
    ErrorReporter,
    NodeConfigError,
    clock_s,
    declare_config,
    main_for,
    make_publisher,
    make_subscription,
    pose_stamped,
    string_msg,
)
from prophec_msgs_py.scene_graph import SceneGraph
from prophec_msgs_py.search import EpisodeState
from prophec_msgs_py.unrequested_episodes import UnrequestedEpisodes
from rclpy.context import Context
from std_msgs.msg import String

from prophec_msgs_py import messages, topics
from prophec_planner.decision import NoCandidateLeaves, SearchPlanner, SearchState, observed_target_container
from prophec_planner.factory import make_planner
from prophec_planner.link_model_choice import choose_link_model
from prophec_planner.nodes.markers import belief_markers, scene_graph_markers
from prophec_planner.methods import PlannerFamily, method_spec
from prophec_planner.nodes.admission import RequestAdmission
from prophec_planner.nodes.config import (
    MODEL_LOAD_REPORT_S,
    TICK_PERIOD_S,
    WAITING_REPORT_S,
    PlannerNodeConfig,
    load_link_model,
    preload_kinds,
)
from prophec_planner.nodes.decision_worker import DecisionWorker, describe_exception
from prophec_planner.nodes.experience_wiring import ExperienceWiring
from prophec_planner.nodes.map_intake import MapIntake
from prophec_planner.nodes.table_worker import TableWorker
from prophec_planner.sampling import places_on_map
from prophec_planner.nodes.reporting import EpisodeReporting


class PlannerNode(RequestAdmission, EpisodeReporting, ExperienceWiring, MapIntake, ManagedNode):
    """``context``: the rclpy context to live in (None = the process default; in-process tests and
    composition pass their own)."""

    def __init__(self, context: Context | None = None) -> None:
        super().__init__(topics.PLANNER_NODE, context=context)

    def configure(self) -> None:
        """Parameters, resources, publishers, subscriptions and timers (lifecycle ``configure``)."""
        self.config: PlannerNodeConfig = declare_config(self, PlannerNodeConfig, self._apply_config)
        self.link_model: LinkModel | None = load_link_model(self.config.link_model_file)
        self.errors = ErrorReporter(self, topics.ERRORS)
        self._open_experience(self.config.experience_store, self.config.experience_read_only,
                              self.config.experience_reset)
        self.tracker = GraphTracker(self, self.errors, self.config.graph_wait_s, self._on_map_info,
                                    max_seq_gap=self.config.max_seq_gap)
        self._start_map_intake()
        self.goal_pub = make_publisher(self, topics.LEAF_GOAL)
        self.goal_pose_pub = make_publisher(self, topics.GOAL_POSE)
        self.status_pub = make_publisher(self, topics.EPISODE_STATUS)
        self.graph_markers_pub = make_publisher(self, topics.MARKERS_SCENE_GRAPH)
        self.belief_markers_pub = make_publisher(self, topics.MARKERS_BELIEF)
        make_subscription(self, topics.SEARCH_REQUEST, self._on_request)
        make_subscription(self, topics.SCENE_GRAPH, self._on_graph)
        make_subscription(self, topics.OBSERVATION, self._on_observation)
        make_subscription(self, topics.GOAL_ACK, self._on_ack)
        make_subscription(self, topics.ARRIVAL, self._on_arrival)
        #: Observations waiting for an executor arrival and a graph version that explain them.
        self.candidates: dict[int, list[tuple[messages.Observation, str]]] = {}
        #: (episode, decision) -> (leaf, reached) of the executor's arrivals (bounded, oldest first).
        self.arrivals: dict[tuple[str, int], set[tuple[str, bool]]] = {}
        self.acks: dict[int, tuple[messages.GoalAck, float]] = {}  # decision -> executor's ack, received (s)
        self.cancels = CancelWatch(self, self.errors)
        self.request: messages.SearchRequest | None = None
        self.ledger = RequestLedger()
        self.record = self._read_record(self.config.episode_record_file)
        self.unrequested = UnrequestedEpisodes()
        self.planner: SearchPlanner | None = None
        self.planner_link_model: LinkModel | None = None  # the model ``planner`` was made with
        self.model_episode = ""  # the episode whose link model was chosen from its graph
        self.observations: dict[int, messages.Observation] = {}
        self.early_observations: Backlog[tuple[messages.Observation, str]] = Backlog()
        self.goals: dict[int, messages.LeafGoal] = {}  # decisions this process made
        self.final: messages.EpisodeStatus | None = None
        self.goal_sent_s: float = 0.0  # when the current goal was last (re-)sent (node clock s)
        self.progress_s: float = clock_s(self)  # when the episode last moved on (node clock s)
        self.resent = 0
        self.requested_s: float = clock_s(self)  # when the current request arrived (node clock s)
        #: When the node last took a scene-graph message of any episode (node clock s; 0 = never).
        self.graph_traffic_s: float = 0.0
        self.waiting_said: set[str] = set()  # what this episode's statuses already said it waits for
        self.map_wait_since: float | None = None  # when the current decision began waiting for grids (s)
        self._foreign_reported: set[str] = set()
        #: One worker thread decides; the executor thread keeps serving requests, cancels and timers.
        self.worker = DecisionWorker()
        #: The ``preload_priors`` models load in the worker first (decisions queue behind them), so
        #: the node is discoverable at once and no decision's planning clock runs during a load.
        self.preloaded = self.worker.preload(preload_kinds(self.config.preload_priors), self.get_logger())
        #: Another computes grid geodesics when maps and reveals arrive (planners that measure on them).
        self.tables = TableWorker()
        self._closing = False
        self.create_timer(TICK_PERIOD_S, self._tick)
        self.get_logger().info("planner ready; waiting for a search request")

    def _read_record(self, path: str) -> EpisodeRecord:
        """The finished episodes of earlier processes, known to the ledger before any request comes
        (subscriptions deliver nothing until the node spins, after ``configure``)."""
        try:
            record = EpisodeRecord(path)
            finished = record.load()
        except (OSError, sqlite3.Error) as exc:
            raise NodeConfigError(f"episode_record_file {path!r}: {exc}") from exc
        for status in finished:
            self.ledger.finish(status.episode_id, f"{status.state.value}: {status.reason}" if status.reason
                               else status.state.value)
        if path:
            self.get_logger().info(f"episode record {path}: {len(finished)} finished episodes")
        return record

    def _apply_config(self, config: PlannerNodeConfig) -> None:
        """A run-time parameter change (``link_model_file`` is read-only, so the model stays)."""
        self.config = config
        self.tracker.snapshot_wait_s = config.graph_wait_s
        self.tracker.max_seq_gap = config.max_seq_gap

    # -- episodes ---------------------------------------------------------------------------------

    def _admission_model(self) -> LinkModel:
        """The model a request's planner is first made with (which checks the request): the file's, else
        the household tables; ``_choose_link_model`` applies the rule once the first graph is here."""
        return self.link_model if self.link_model is not None else default_link_model()

    def _checked_planner(self, request: messages.SearchRequest) -> SearchPlanner:
        """The planner for ``request``; raises what the factory raises for a request it refuses."""
        return make_planner(request.method, request.planner, self._admission_model(), store=self.experience)

    def _start_episode(self, request: messages.SearchRequest, planner: SearchPlanner) -> None:
        """Make ``request`` (accepted by the ledger) the current episode, with a fresh state."""
        self._experience_close()  # the previous episode's record, finished with what arrived
        self.request, self.planner, self.planner_link_model = request, planner, self._admission_model()
        self.tracker.reset(request.episode_id)
        self.observations, self.goals, self.final, self.acks = {}, {}, None, {}
        self.candidates = {}
        self.progress_s = self.requested_s = clock_s(self)
        self.waiting_said = set()
        self.map_wait_since = None

    def _choose_link_model(self, request: messages.SearchRequest, graph: SceneGraph) -> None:
        """Once per episode, at its first decision (the first graph is here): the model of the rule
        (``link_model_choice.choose_link_model``) for this graph and house, unless ``link_model_file``
        names one, which always wins. The planner is remade only when the rule picks another model
        than the one it was made with."""
        if self.model_episode == request.episode_id:
            return
        self.model_episode = request.episode_id
        if self.link_model is not None:
            return
        chosen = choose_link_model(graph, self.tracker.house_id, self.config.household_tables)
        if chosen is self.planner_link_model:
            return
        self.planner = make_planner(request.method, request.planner, chosen, store=self.experience)
        self.planner_link_model = chosen
        self.get_logger().info(f"episode {request.episode_id}: link model {chosen.source!r} for house "
                               f"{self.tracker.house_id or '?'}")

    def _on_graph(self, msg: String) -> None:
        changed = self.tracker.on_message(msg)
        self.graph_traffic_s = clock_s(self)  # after the decode: time spent digesting is no silence
        self._note_traffic(topics.SCENE_GRAPH.name, self.tracker.last_update_episode)
        if changed and self.tracker.graph is not None:
            self._experience_track()
            self.graph_markers_pub.publish(scene_graph_markers(self.tracker.graph, self.get_clock().now().to_msg()))
            self._prepare_tables(self.tracker.graph, None)

    def _prepare_tables(self, graph: SceneGraph | None, robot_node: str | None) -> None:
        """Hand the episode's maps and ``graph`` to the table worker, when the current request's
        planner measures on grid geodesics (``uses_geodesics``) or places its completions on the
        map's unseen space (``places_on_map``)."""
        request, planner = self.request, self.planner
        if request is None or planner is None:
            return
        geodesics = bool(getattr(planner, "uses_geodesics", False))
        completes = method_spec(request.method).planner in (PlannerFamily.PROPHEC, PlannerFamily.PROPHEC_PLUS)
        unseen = completes and places_on_map(request.planner)
        if not (geodesics or unseen) or self.tracker.source is None:
            return  # nothing to prepare, or the episode's sim instance is not known yet: no maps
        ready, maps, _ = self.episode_maps()
        if ready and maps is not None:
            self.tables.prepare(maps, graph, robot_node, request.planner.leaf_rule, geodesics, unseen)

    def goals_made(self) -> list[int]:
        return sorted(set(self.goals) | set(self.observations))

    @staticmethod
    def _hallucinates(request: messages.SearchRequest) -> bool:
        return method_spec(request.method).planner is PlannerFamily.PROPHEC

    def end_running_episode(self, why: str) -> bool:
        """The planner stops serving (deactivate, shutdown, a stop signal): the running episode ends
        FAILED naming it, and a cancel stops the executor's drive and the sim's checks."""
        request = self.request
        if request is None or self.final is not None:
            return False
        self._status(EpisodeState.FAILED, f"{why} during the episode: the planner stopped serving it")
        self.cancels.send(request.episode_id, f"{why} during the episode")
        return True

    def destroy_node(self) -> None:
        self._closing = True
        self.worker.shutdown()
        self.tables.shutdown()
        if hasattr(self, "experience"):
            self._shutdown_experience()
        record = getattr(self, "record", None)
        if record is not None:
            record.close()
        super().destroy_node()

    # -- goals ----------------------------------------------------------------------------------------

    def _publish_goal(self, goal: messages.LeafGoal) -> None:
        self.goal_sent_s = clock_s(self)
        self.goal_pub.publish(string_msg(goal))

    def _resend_if_unanswered(self, k: int) -> None:
        """Re-send goal ``k`` on evidence of loss: no executor acknowledgement (``GoalAck``) within
        ``goal_resend_s`` of sending it, or no observation within the acknowledged drive time plus
        ``goal_resend_s`` (the goal, the arrival or the observation may have been lost; a restarted
        executor resumes from it too). A long drive that was acknowledged is not a loss."""
        now = clock_s(self)
        ack = self.acks.get(k)
        if ack is None:
            overdue, what = now - self.goal_sent_s > self.config.goal_resend_s, "acknowledgement"
        else:
            acked, acked_s = ack
            overdue = now - max(acked_s, self.goal_sent_s) > acked.expected_s + self.config.goal_resend_s
            what = f"observation ({acked.expected_s:.1f} s drive acknowledged)"
        if overdue:
            self.resent += 1
            self.get_logger().warning(
                f"no {what} for decision {k} ({self.goals[k].node_id}) within {self.config.goal_resend_s} s: "
                f"re-sending the goal (re-send {self.resent})"
            )
            self._publish_goal(self.goals[k])

    # -- the decision loop ----------------------------------------------------------------------------

    def _tick(self) -> None:
        self._end_overdue_unrequested()
        request, planner = self.request, self.planner
        if request is None or planner is None or self.final is not None:
            return
        self._prepare_tables(self.tracker.graph, None)  # the table of maps that arrived (once per map and graph)
        self._promote()
        k = len(self.observations)
        cancel = self.cancels.cancelled(request.episode_id)
        if cancel is not None:
            self._status(EpisodeState.FAILED, f"cancelled by {cancel.requester}" + (f": {cancel.reason}" if cancel.reason else ""))
            return
        if self.tracker.conflict:
            self._status(EpisodeState.FAILED, f"decision {k}: {self.tracker.conflict}")
            return
        if clock_s(self) - self.progress_s > self.config.decision_timeout_s:
            waiting = f"the observation of goal {k}" if k in self.goals else f"the graph version decision {k} needs"
            self._status(EpisodeState.FAILED, f"no progress for {self.config.decision_timeout_s} s waiting for {waiting} "
                                              f"({self.resent} goal re-sends, {self.tracker.snapshot_requests} snapshot "
                                              "requests)")
            return
        if k > 0:
            last = self.observations[k - 1]
            if last.found:
                self._status(EpisodeState.FOUND, f"{request.target} found at {last.node_reached}", last.node_reached)
                return
        if k in self.goals:
            checked = f"executor checked {k}"  # once per decision: a graph query, not every tick
            if checked not in self.waiting_said and clock_s(self) - self.progress_s > WAITING_REPORT_S:
                self.waiting_said.add(checked)
                if not self._executor_listens():
                    self._say_waiting(f"executor {k}", EpisodeState.SEARCHING,
                                      f"decision {k}: {self.goals[k].node_id}; waiting for an executor (no node "
                                      f"{topics.EXECUTOR_NODE!r} subscribes to {topics.LEAF_GOAL.name})")
            self._resend_if_unanswered(k)  # waiting for the observation of decision k
            return
        if self.tracker.graph is None and not self.goals_made() and self._first_graph_overdue():
            return
        needed_seq = self.observations[k - 1].graph_seq if k > 0 else 0
        if not self.tracker.wait_for(needed_seq, f"decision {k}"):
            return
        if self.tracker.seq > needed_seq:
            # A restarted planner can hold later graph versions before the latched observations that
            # explain them arrive: deciding now would plan decision k on a later world. Wait for them
            # (decision_timeout_s still ends a wait that never resolves).
            return
        self._decide_next(request, k)

    def _decide_next(self, request: messages.SearchRequest, k: int) -> None:
        """Decision ``k`` on the graph it needs (which is here): start it, or publish its goal once done."""
        graph = self.tracker.graph
        assert graph is not None
        visible_at = observed_target_container(graph, request.target) if k == 0 else None
        if visible_at is not None:
            self._status(EpisodeState.FOUND, f"{request.target} found at {visible_at} (visible at the start)",
                         visible_at)
            return
        if k >= request.planner.max_decisions:
            self._status(EpisodeState.FAILED, f"step limit of {request.planner.max_decisions} decisions reached")
            return
        tried = frozenset(self.observations[i].node_reached for i in range(k))
        reached = [self.observations[i].node_reached for i in range(k) if self.observations[i].reached]
        try:
            robot_node = reached[-1] if reached else messages.start_room_of(request, graph)
        except ValueError as exc:
            self._status(EpisodeState.FAILED, str(exc))
            return
        ready, maps, missing = self.episode_maps()
        if not ready:
            now = clock_s(self)
            if self.map_wait_since is None:
                self.map_wait_since = now
            if now - self.map_wait_since > self.config.map_wait_s:
                self._status(EpisodeState.FAILED, f"decision {k}: no floor plan within map_wait_s = "
                                                  f"{self.config.map_wait_s:g} s: {missing}")
            elif now - self.map_wait_since > max(WAITING_REPORT_S, self.config.map_announce_wait_s):
                self._say_waiting(f"maps {k}", EpisodeState.SEARCHING, f"decision {k}: waiting for {missing}")
            return
        self.map_wait_since = None
        self._choose_link_model(request, graph)
        planner = self.planner
        assert planner is not None

        def unwanted() -> bool:
            return self._closing or self.request is not request or self.final is not None

        state = SearchState(graph, robot_node, request.target, tried, k, maps)
        self._experience_track()
        self._experience_prior_start(planner)
        self._prepare_tables(graph, robot_node)
        future = self.worker.decision(request.episode_id, k, planner, state, self.config.max_planning_s, unwanted)
        if future is None:
            return  # deciding in the worker; requests, cancels and timeouts are handled meanwhile
        try:
            decided = future.result()
            decision = decided.decision
            position = graph.node(decision.leaf).stand_point
            goal = messages.LeafGoal.from_decision(
                decision, episode_id=request.episode_id, decision_index=k, position=position
            )
        except NoCandidateLeaves:
            unreached = sum(1 for i in range(k) if not self.observations[i].reached)
            reason = "no untried leaf remains" + (f" ({unreached} goals were unreachable)" if unreached else "")
            self._status(EpisodeState.EXHAUSTED, reason)
            return
        except Exception as exc:  # noqa: BLE001 (any planner failure ends the episode, never the node)
            # A state the planner refuses (PlannerError), a planner bug, a prior that cannot load, or
            # a decision the contract rejects: fail this episode loudly and serve the next request.
            self.get_logger().error(f"decision {k} of episode {request.episode_id} failed:\n{traceback.format_exc()}")
            self.errors.report(topics.OBSERVATION.name, f"decision {k} impossible: {describe_exception(exc)}")
            self._status(EpisodeState.FAILED, f"decision {k}: {describe_exception(exc)}")
            return
        if decided.load_s >= MODEL_LOAD_REPORT_S:
            self.get_logger().info(f"decision {k}: language model of {request.method.value} loaded and checked in "
                                   f"{decided.load_s:.2f} s before its planning clock started")
        used = decision.completions
        if self._hallucinates(request) and used < request.planner.hallucinations:
            self.get_logger().warning(
                f"decision {k}: planning budget of {self.config.max_planning_s:g} s (max_planning_s) spent after "
                f"{used} of {request.planner.hallucinations} completions")
        self.goals[k] = goal
        self.progress_s = clock_s(self)
        stamp = self.get_clock().now().to_msg()
        self._publish_goal(goal)
        self.goal_pose_pub.publish(pose_stamped(position, 0.0, stamp))
        self.belief_markers_pub.publish(belief_markers(graph, decision.belief, decision.leaf, stamp))
        self._status(EpisodeState.SEARCHING, f"decision {k}: {decision.leaf}")
        self.get_logger().info(messages.describe(goal))


def main() -> None:
    main_for(PlannerNode)


if __name__ == "__main__":
    main()

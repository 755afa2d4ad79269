"""Verification (``verify_episode``) re-runs the planner library on a bag's recorded inputs (search
request with its seed and parameters, scene-graph updates, observations) exactly as the planner
node does, and compares every decision with the recorded ``LeafGoal``: the regression test for
planner changes.

A PROPHE-C decision the node's planning budget (``max_planning_s``) cut short rests on the first k
of its ``hallucinations`` completions, and its goal records them (one first action per completion,
``Decision.completions``). The replay uses exactly that count (``PlanningBudget.max_completions``),
so a budget-cut decision verifies on any host, however fast, instead of being compared with the
full decision the node never made.
"""

from __future__ import annotations

import logging
import math
import typing
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field, replace
from typing import Any

from prophec_msgs_py.link_model import LinkModel
from prophec_msgs_py.scene_graph import SceneGraph
from prophec_msgs_py.search import EpisodeState, Method, PlannerConfig

from prophec_msgs_py import messages, topics
from prophec_planner.planner_maps import PlannerMaps

from prophec_sim.bags.episodes import EpisodeRecord, episodes_of
from prophec_sim.bags.maps import episode_maps, recorded_map_book
from prophec_sim.bags.storage import BagContents, BagError, MissingTopics

if typing.TYPE_CHECKING:
    from prophec_planner.decision import PlanningBudget

log = logging.getLogger(__name__)


#: Topics ``verify`` needs (the planner's inputs and its recorded outputs).
VERIFY_TOPICS = (topics.SEARCH_REQUEST.resolved(), topics.SCENE_GRAPH.resolved(), topics.LEAF_GOAL.resolved())


#: Belief entries shown per side in a divergence report.
BELIEF_TOP_K = 5


def _action_list(actions: tuple[str, ...]) -> str:
    """First actions for a report; a method without rollouts (greedy, random) has none."""
    return ", ".join(actions) if actions else "none (the method samples no rollouts)"


@dataclass(frozen=True)
class Divergence:
    """The first decision where the replayed planner disagrees with the bag."""

    decision_index: int
    expected: str                    # recorded goal node id, or "<state>" when the episode ended there
    got: str                         # replayed leaf, or "<state>" when the replay ended the episode
    expected_first_actions: tuple[str, ...] = ()
    got_first_actions: tuple[str, ...] = ()
    expected_belief: Mapping[str, float] = field(default_factory=dict)
    got_belief: Mapping[str, float] = field(default_factory=dict)

    def describe(self) -> str:
        some = bool(self.expected_first_actions or self.got_first_actions)

        def actions(values: tuple[str, ...]) -> str:
            if not some:
                return ""
            return f" (first actions {', '.join(values)})" if values else " (no first actions)"

        def top(belief: Mapping[str, float]) -> str:
            best = sorted(belief.items(), key=lambda kv: (-kv[1], kv[0]))[:BELIEF_TOP_K]
            return ", ".join(f"{k} {v:.3f}" for k, v in best) or "-"

        if self.expected != self.got:
            what = (f"expected {self.expected}{actions(self.expected_first_actions)}, "
                    f"got {self.got}{actions(self.got_first_actions)}")
        else:  # the same goal: say what differs instead of "expected X, got X"
            what = (f"the same goal {self.expected}, other first actions: recorded "
                    f"{_action_list(self.expected_first_actions)}, replayed {_action_list(self.got_first_actions)}")
        return (f"decision {self.decision_index}: {what}\n"
                f"  recorded belief: {top(self.expected_belief)}\n  replayed belief: {top(self.got_belief)}")

    def to_dict(self) -> dict[str, Any]:
        return {
            "decision_index": self.decision_index, "expected": self.expected, "got": self.got,
            "expected_first_actions": list(self.expected_first_actions),
            "got_first_actions": list(self.got_first_actions),
            "expected_belief": dict(self.expected_belief), "got_belief": dict(self.got_belief),
        }


@dataclass(frozen=True)
class VerifyResult:
    """Outcome of one episode's verification."""

    episode_id: str
    method: Method
    decisions: int                    # recorded goals re-decided identically
    divergence: Divergence | None
    outcome: str                      # replayed outcome: found / exhausted / failed / diverged / unfinished
    outcome_matched: bool = False     # the replay ended the episode as the bag's terminal status says
    note: str = ""
    max_belief_diff: float = 0.0      # largest |recorded - replayed| belief entry over the matching decisions

    @property
    def ok(self) -> bool:
        return self.divergence is None

    def describe(self) -> str:
        head = f"episode {self.episode_id} ({self.method.value}): "
        if self.divergence is not None:
            return head + "DIVERGENCE at " + self.divergence.describe()
        outcome = f"outcome {self.outcome} matches" if self.outcome_matched else f"outcome {self.outcome}"
        return (head + f"{self.decisions} decisions match the bag; {outcome}; largest belief difference "
                f"{self.max_belief_diff:.2e}" + (f" ({self.note})" if self.note else ""))

    def to_dict(self) -> dict[str, Any]:
        return {"episode_id": self.episode_id, "method": self.method.value, "ok": self.ok,
                "decisions": self.decisions, "outcome": self.outcome, "outcome_matched": self.outcome_matched,
                "note": self.note, "max_belief_diff": self.max_belief_diff,
                "divergence": self.divergence.to_dict() if self.divergence else None}


def start_room_of(request: messages.SearchRequest, graph: SceneGraph) -> str:
    """``messages.start_room_of`` with its fault as a ``BagError`` (the bag's request is at fault)."""
    try:
        return messages.start_room_of(request, graph)
    except ValueError as err:
        raise BagError(str(err)) from None


def parse_overrides(items: Sequence[str]) -> dict[str, Any]:
    """``["seed=4", "temperature=0.5"]`` -> typed PlannerConfig field values; bad names/values raise BagError."""
    hints = typing.get_type_hints(PlannerConfig)
    out: dict[str, Any] = {}
    for item in items:
        name, sep, text = item.partition("=")
        name = name.strip()
        if not sep or name not in hints:
            raise BagError(f"--set {item!r}: expected NAME=VALUE with NAME one of {', '.join(PlannerConfig.field_names())}")
        kind = PlannerConfig.text_type(name)
        try:
            out[name] = kind(text) if kind is not int else int(text, 10)
        except ValueError:
            raise BagError(f"--set {item!r}: {text!r} is not a valid {kind.__name__}") from None
    return out


class _GraphCursor:
    """The episode's observed graph, advanced through the recorded updates up to a given seq."""

    def __init__(self, updates: Sequence[messages.SceneGraphUpdate]) -> None:
        self._updates = updates
        self._next = 0
        self._receiver = messages.SceneGraphReceiver()

    def at_least(self, seq: int) -> SceneGraph | None:
        receiver = self._receiver
        while receiver.graph is None or receiver.last_seq is None or receiver.last_seq < seq:
            if self._next >= len(self._updates):
                return None
            update = self._updates[self._next]
            self._next += 1
            try:
                receiver.apply(update)
            except messages.MessageError as exc:  # a gap the sim healed later with a snapshot
                log.info("recorded update seq %d skipped: %s", update.seq, exc)
        return receiver.graph

    @property
    def last_seq(self) -> int:
        seq = self._receiver.last_seq
        return -1 if seq is None else seq


def verify_episode(record: EpisodeRecord, link_model: LinkModel | None = None,
                   overrides: Mapping[str, Any] | None = None, method: Method | None = None,
                   maps: PlannerMaps | None = None) -> VerifyResult:
    """Re-decide every recorded decision of ``record`` with the planner library; stop at the first divergence.

    ``link_model`` None: the one the planner node picks for the episode's graph and house
    (``prophec_planner.link_model_choice.choose_link_model``). Mirrors ``prophec_planner.nodes.planner_node``:
    decision k plans on the graph that includes the update
    named by observation k-1's ``graph_seq``, with tried = goals of observations 0..k-1 and the robot
    at the last reached goal (the start room at first). Raises ``BagError`` when the bag is
    inconsistent (an observation at another node than its goal) or lacks a decision's inputs.
    ``maps``: the floor plans the planner node had (``bags.maps.episode_maps``); a recorded goal that
    names another map digest than theirs is a divergence (the decision was made on other maps).
    """
    from prophec_planner.decision import (
        NoCandidateLeaves,
        SearchState,
        observed_target_container,
    )
    from prophec_planner.factory import make_planner
    from prophec_planner.link_model_choice import choose_link_model
    from prophec_planner.planner import ProphecPlanner

    request = record.request
    try:
        config = replace(request.planner, **(overrides or {}))
    except (ValueError, TypeError) as exc:
        raise BagError(f"episode {record.episode_id}: invalid planner parameters: {exc}") from None
    method = method or request.method
    cursor = _GraphCursor(record.updates)
    first = cursor.at_least(0)
    if link_model is None and first is not None:  # the planner node's rule (``link_model_choice``)
        link_model = choose_link_model(first, record.updates[0].house_id if record.updates else "")
    planner = make_planner(method, config, link_model)
    terminal = record.terminal
    goals, observations = record.goals, record.observations
    matched = 0
    max_diff = 0.0

    def result(outcome: str, divergence: Divergence | None = None, note: str = "",
               outcome_matched: bool = False) -> VerifyResult:
        return VerifyResult(record.episode_id, method, matched, divergence, outcome, outcome_matched, note, max_diff)

    def ended(k: int, state: EpisodeState, reason: str) -> VerifyResult:
        """The replay ends the episode before decision k: compare with the bag."""
        if k in goals:
            goal = goals[k]
            return result("diverged", Divergence(k, goal.node_id, f"<{state.value}: {reason}>",
                                                 tuple(goal.first_actions), (), dict(goal.belief), {}))
        if terminal is None:
            return result(state.value, note="the bag has no terminal status to compare")
        if terminal.state is not state:
            return result("diverged", Divergence(k, f"<{terminal.state.value}: {terminal.reason}>",
                                                 f"<{state.value}: {reason}>"))
        return result(state.value, outcome_matched=True)

    k = 0
    while True:
        if k > 0:
            last = observations.get(k - 1)
            if last is None:
                return result("unfinished", note=f"the bag ends before observation {k - 1}")
            if last.node_reached != goals[k - 1].node_id:
                raise BagError(f"episode {record.episode_id}: observation {k - 1} is at {last.node_reached!r} but "
                               f"goal {k - 1} was {goals[k - 1].node_id!r}: inconsistent bag")
            if last.found:
                return ended(k, EpisodeState.FOUND, f"{request.target} found at {last.node_reached}")
        needed = observations[k - 1].graph_seq if k > 0 else 0
        graph = cursor.at_least(needed)
        if graph is None:
            if k in goals or terminal is not None:
                raise BagError(f"episode {record.episode_id}: decision {k} needs scene-graph seq {needed}, the bag's "
                               f"updates end at seq {cursor.last_seq}")
            return result("unfinished", note=f"the bag ends before scene-graph seq {needed}")
        if k == 0 and (visible := observed_target_container(graph, request.target)) is not None:
            return ended(k, EpisodeState.FOUND, f"{request.target} visible at the start at {visible}")
        if k >= config.max_decisions:
            return ended(k, EpisodeState.FAILED, f"step limit of {config.max_decisions} decisions")
        tried = frozenset(observations[i].node_reached for i in range(k))
        reached = [observations[i].node_reached for i in range(k) if observations[i].reached]
        robot_node = reached[-1] if reached else start_room_of(request, graph)
        goal = goals.get(k)
        state = SearchState(graph, robot_node, request.target, tried, k, maps)
        try:
            if isinstance(planner, ProphecPlanner):
                decision = planner.decide(state, replay_budget(goal, config))
            else:
                decision = planner.decide(state)
        except NoCandidateLeaves:
            return ended(k, EpisodeState.EXHAUSTED, "no untried leaf remains")
        if goal is None:
            if terminal is None:
                return result("unfinished", note=f"the bag ends before goal {k}")
            return result("diverged", Divergence(k, f"<{terminal.state.value}: {terminal.reason}>", decision.leaf, (),
                                                 tuple(decision.first_actions), {}, dict(decision.belief)))
        if goal.map_digest is not None and goal.map_digest != decision.map_digest:
            return result("diverged", Divergence(k, f"<map {goal.map_digest[:12]}>",
                                                 f"<map {(decision.map_digest or 'none')[:12]}>"),
                          note="the recorded decision used other floor plans than the bag's map messages give")
        if goal.node_id != decision.leaf or tuple(goal.first_actions) != tuple(decision.first_actions):
            return result("diverged", Divergence(k, goal.node_id, decision.leaf, tuple(goal.first_actions),
                                                 tuple(decision.first_actions), dict(goal.belief),
                                                 dict(decision.belief)))
        for key in set(goal.belief) | set(decision.belief):
            max_diff = max(max_diff, abs(goal.belief.get(key, 0.0) - float(decision.belief.get(key, 0.0))))
        matched += 1
        k += 1


def replay_budget(goal: messages.LeafGoal | None, config: PlannerConfig) -> PlanningBudget | None:
    """The budget a PROPHE-C decision is replayed with: the completion count its goal records when
    that is fewer than ``config.hallucinations`` (the node's clock cut it), else none (the full
    decision; a goal claiming more completions than the request allows then diverges, as it should)."""
    from prophec_planner.decision import PlanningBudget

    if goal is None:
        return None
    used = len(goal.first_actions)
    if 0 < used < config.hallucinations:
        return PlanningBudget(math.inf, max_completions=used)
    return None


def verify_bag(contents: BagContents, link_model: LinkModel | None = None, overrides: Mapping[str, Any] | None = None,
               method: Method | None = None, episode_id: str | None = None) -> list[VerifyResult]:
    """Verify every episode of the bag (or the one named); ``MissingTopics`` when there is nothing to verify."""
    contents.require(VERIFY_TOPICS, "verify needs the search request, scene-graph updates and recorded goals")
    grouped = episodes_of(contents)
    chosen = [r for r in grouped.episodes if episode_id is None or r.episode_id == episode_id]
    if not chosen:
        known = ", ".join(r.episode_id for r in grouped.episodes) or "none"
        raise MissingTopics(f"{contents.path}: no episode {episode_id!r} in the bag (episodes: {known})"
                            if episode_id else f"{contents.path}: no decodable search request in the bag")
    book, announced = recorded_map_book(contents)
    results = []
    for record in chosen:
        if not record.goals and record.terminal is None:
            raise MissingTopics(f"{contents.path}: episode {record.episode_id} has no recorded goals and no "
                                "terminal status: nothing to compare")
        maps, missing = episode_maps(book, announced, record)
        if missing:
            log.warning("episode %s: %s in the bag; replaying without maps", record.episode_id, missing)
        results.append(verify_episode(record, link_model, overrides, method, maps))
    return results

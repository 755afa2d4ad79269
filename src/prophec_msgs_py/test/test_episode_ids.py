"""The request rule (``episode_ids.RequestLedger``): an id runs once, and the newest-issued request wins
whatever order the requests arrive in, so the sim, planner and executor reach the same verdict.

The bug this guards (tests/test_requests.py under load): two clients' requests reached the nodes in
different orders and each node let the latest arrival preempt, so they disagreed on the episode.
"""

from __future__ import annotations

import itertools
from dataclasses import dataclass, field

import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from prophec_msgs_py.episode_ids import RequestLedger, RequestOrder, Verdict, superseded_reason
from prophec_msgs_py.messages import SearchRequest
from prophec_msgs_py.search import Method, PlannerConfig, Scenario

#: Source timestamps of the two back-to-back requests (ns): b issued 3 ms after a.
A_NS = 1_700_000_000_000_000_000
B_NS = A_NS + 3_000_000
#: Bounds of the generated request sets: how many requests, and the timestamp range (ns; small, so
#: ties happen).
MAX_REQUESTS = 6
MAX_SOURCE_NS = 5


def _request(episode_id: str, target: str = "book") -> SearchRequest:
    return SearchRequest(episode_id=episode_id, target=target, method=Method.GREEDY_DOMAIN,
                         scenario=Scenario.PARTIALLY_OBSERVED, start_room="living_room0",
                         planner=PlannerConfig(seed=3))


@dataclass
class NodeRun:
    """What one node does with a sequence of arrivals, as the nodes do it: NEW starts the episode
    (preempting the running one), SUPERSEDED never runs, the rest is ignored."""

    ledger: RequestLedger = field(default_factory=RequestLedger)
    verdicts: dict[str, Verdict] = field(default_factory=dict)
    preempted_by: dict[str, str] = field(default_factory=dict)  # episode -> the request that ended it

    def receive(self, request: SearchRequest, order: RequestOrder) -> Verdict:
        verdict, _ = self.ledger.classify(request, order)
        self.verdicts.setdefault(request.episode_id, verdict)
        if verdict is Verdict.NEW:
            if self.ledger.current is not None:
                self.preempted_by[self.ledger.current] = request.episode_id
            self.ledger.accept(request, order)
        elif verdict is Verdict.SUPERSEDED:
            self.preempted_by[request.episode_id] = self.ledger.supersede(request)
        return verdict


def _run(arrivals: list[tuple[SearchRequest, RequestOrder]]) -> NodeRun:
    node = NodeRun()
    for request, order in arrivals:
        node.receive(request, order)
    return node


def test_back_to_back_requests_end_the_same_in_both_arrival_orders() -> None:
    a, b = _request("b2b-a"), _request("b2b-b")
    a_order, b_order = RequestOrder(A_NS, "b2b-a"), RequestOrder(B_NS, "b2b-b")
    a_first = _run([(a, a_order), (b, b_order)])
    b_first = _run([(b, b_order), (a, a_order)])
    assert a_first.verdicts == {"b2b-a": Verdict.NEW, "b2b-b": Verdict.NEW}  # b preempts the running a
    assert b_first.verdicts == {"b2b-b": Verdict.NEW, "b2b-a": Verdict.SUPERSEDED}  # a arrives late: never runs
    for node in (a_first, b_first):
        assert node.ledger.current == "b2b-b"
        assert node.preempted_by == {"b2b-a": "b2b-b"}


def test_a_superseded_request_is_named_with_its_newer_rival() -> None:
    ledger = RequestLedger()
    ledger.accept(_request("b2b-b"), RequestOrder(B_NS, "b2b-b"))
    verdict, why = ledger.classify(_request("b2b-a"), RequestOrder(A_NS, "b2b-a"))
    assert verdict is Verdict.SUPERSEDED
    assert "'b2b-a' superseded" in why and "'b2b-b'" in why and "3.000 ms" in why
    assert ledger.supersede(_request("b2b-a")) == "b2b-b"
    assert "preempted by request 'b2b-b'" in superseded_reason("b2b-a", "b2b-b")
    assert ledger.current == "b2b-b", "a superseded request does not become current"
    again, why_again = ledger.classify(_request("b2b-a"), RequestOrder(A_NS, "b2b-a"))  # a re-delivery
    assert again is Verdict.REPEAT and "superseded by request 'b2b-b'" in why_again


def test_equal_source_timestamps_are_ordered_by_episode_id() -> None:
    for arrivals in itertools.permutations(["tie-a", "tie-b", "tie-c"]):
        node = _run([(_request(i), RequestOrder(A_NS, i)) for i in arrivals])
        assert node.ledger.current == "tie-c", arrivals
        assert node.preempted_by["tie-a"] in ("tie-b", "tie-c") and node.preempted_by["tie-b"] == "tie-c"


def test_a_request_arriving_after_its_newer_rival_ended_is_still_superseded() -> None:
    """The ledger does not ask whether the newer episode still runs: the sim and executor learn its
    end from the planner's status at other times, so a rule that did would let them disagree."""
    ledger = RequestLedger()
    ledger.accept(_request("done"), RequestOrder(B_NS, "done"))  # ran and ended (FOUND) long ago
    verdict, _ = ledger.classify(_request("late"), RequestOrder(A_NS, "late"))
    assert verdict is Verdict.SUPERSEDED


def test_a_newer_request_a_node_rejected_still_supersedes_older_ones() -> None:
    """``saw`` records a NEW request's order before the node checks its contents (a start room the
    house lacks): the older request must not run on that node while the others moved on."""
    ledger = RequestLedger()
    ledger.saw(RequestOrder(B_NS, "bad-room"))
    assert ledger.classify(_request("older"), RequestOrder(A_NS, "older"))[0] is Verdict.SUPERSEDED
    assert ledger.current is None


def test_bag_playback_one_writer_in_order_runs_every_request_in_turn() -> None:
    """``prophec_bag play``: one writer, source timestamps = play time, recorded order kept."""
    play_ns = [A_NS + k * 1_000 for k in range(4)]
    node = _run([(_request(f"bag-{k}"), RequestOrder(ns, f"bag-{k}")) for k, ns in enumerate(play_ns)])
    assert set(node.verdicts.values()) == {Verdict.NEW}
    assert node.ledger.current == "bag-3"
    assert node.preempted_by == {"bag-0": "bag-1", "bag-1": "bag-2", "bag-2": "bag-3"}


def test_repeats_and_conflicts_keep_their_verdicts() -> None:
    ledger = RequestLedger()
    ledger.accept(_request("e1"), RequestOrder(A_NS, "e1"))
    assert ledger.classify(_request("e1"), RequestOrder(A_NS, "e1"))[0] is Verdict.CURRENT
    ledger.accept(_request("e2"), RequestOrder(B_NS, "e2"))
    verdict, why = ledger.classify(_request("e1"), RequestOrder(B_NS + 1, "e1"))  # re-sent later
    assert verdict is Verdict.REPEAT and "already ran" in why
    verdict, why = ledger.classify(_request("e1", target="milk"), RequestOrder(B_NS + 2, "e1"))
    assert verdict is Verdict.CONFLICT and "target" in why


def test_bad_orders_are_refused_with_the_reason() -> None:
    with pytest.raises(ValueError, match="negative"):
        RequestOrder(-1, "x")
    with pytest.raises(ValueError, match="names episode 'y'"):
        RequestLedger().classify(_request("x"), RequestOrder(A_NS, "y"))


@st.composite
def _request_sets(draw: st.DrawFn) -> tuple[list[RequestOrder], list[list[int]]]:
    """Distinct ids with (possibly equal) timestamps, and three arrival permutations (three nodes)."""
    count = draw(st.integers(min_value=1, max_value=MAX_REQUESTS))
    orders = [RequestOrder(draw(st.integers(min_value=0, max_value=MAX_SOURCE_NS)), f"r{k}") for k in range(count)]
    permutations = [draw(st.permutations(list(range(count)))) for _ in range(3)]
    return orders, permutations


@settings(max_examples=200, derandomize=True, deadline=None)
@given(_request_sets())
def test_every_arrival_order_reaches_the_verdict_of_the_plain_rule(case: tuple[list[RequestOrder], list[list[int]]]
                                                                  ) -> None:
    """Slow twin: the episode that runs last is simply the greatest (timestamp, id); every other
    request ends, preempted or superseded, by a newer one. Three nodes, three arrival orders."""
    orders, permutations = case
    newest = max(orders)
    currents = set()
    for permutation in permutations:
        node = _run([(_request(orders[k].episode_id), orders[k]) for k in permutation])
        currents.add(node.ledger.current)
        assert set(node.preempted_by) == {o.episode_id for o in orders} - {newest.episode_id}
        by_id = {o.episode_id: o for o in orders}
        assert all(by_id[newer] > by_id[old] for old, newer in node.preempted_by.items())
    assert currents == {newest.episode_id}

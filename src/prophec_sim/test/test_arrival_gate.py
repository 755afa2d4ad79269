"""The sim's arrival gate: an arrival is checked only at its decision's goal leaf, waits for a goal not
heard yet, and is history (checked) before the newest goal of its episode."""

from __future__ import annotations

from prophec_msgs_py import messages
from prophec_msgs_py.search import Method
from prophec_sim.nodes.arrival_gate import MAX_EPISODES, MAX_WAITING_PER_DECISION, GoalBook, Verdict, keep_waiting


def _goal(episode: str, index: int, leaf: str) -> messages.LeafGoal:
    return messages.LeafGoal(episode_id=episode, decision_index=index, node_id=leaf, position=(0.0, 0.0),
                             method=Method.PROPHEC_DOMAIN, belief={leaf: 1.0})


def _arrival(episode: str, index: int, leaf: str) -> messages.Arrival:
    return messages.Arrival(episode_id=episode, decision_index=index, node_id=leaf, path_length_m=1.0)


def test_only_the_goals_leaf_is_checked_and_another_is_rejected_naming_the_goal() -> None:
    book = GoalBook()
    assert book.judge(_arrival("e", 0, "sofa0"))[0] is Verdict.WAIT  # no goal heard yet
    book.add(_goal("e", 0, "sofa0"))
    assert book.judge(_arrival("e", 0, "sofa0")) == (Verdict.CHECK, "")
    verdict, why = book.judge(_arrival("e", 0, "fridge0"))
    assert verdict is Verdict.REJECT and "'fridge0' not checked: goal 0 was 'sofa0'" in why
    assert book.judge(_arrival("e", 1, "fridge0"))[0] is Verdict.WAIT  # the next decision's goal is not out yet
    assert book.judge(_arrival("other", 0, "sofa0"))[0] is Verdict.WAIT  # goals are per episode


def test_arrivals_before_the_newest_goal_are_history_and_checked() -> None:
    book = GoalBook()
    book.add(_goal("e", 3, "bed0"))  # a restarted sim hears only the latched current goal
    assert book.judge(_arrival("e", 1, "sofa0"))[0] is Verdict.CHECK
    assert book.judge(_arrival("e", 3, "sofa0"))[0] is Verdict.REJECT


def test_the_book_and_the_waiting_arrivals_are_bounded() -> None:
    book = GoalBook()
    for i in range(MAX_EPISODES + 1):
        book.add(_goal(f"e{i}", 0, "sofa0"))
    assert book.judge(_arrival("e0", 0, "fridge0"))[0] is Verdict.WAIT  # the oldest episode was forgotten
    assert book.judge(_arrival(f"e{MAX_EPISODES}", 0, "fridge0"))[0] is Verdict.REJECT
    waiting: list[tuple[messages.Arrival, str]] = []
    for i in range(MAX_WAITING_PER_DECISION):
        assert keep_waiting(waiting, _arrival("e", 0, f"leaf{i}"), "")
    assert keep_waiting(waiting, _arrival("e", 0, "leaf0"), "")  # a duplicate is kept once
    assert not keep_waiting(waiting, _arrival("e", 0, "one-more"), "")
    assert len(waiting) == MAX_WAITING_PER_DECISION

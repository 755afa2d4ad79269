"""One request must not stall the planner: a decision runs in a worker thread within
``max_planning_s``, and requests and cancels are handled while it runs.

At the parameter maxima an unbudgeted decision takes about 14.5 s on this house, and a decision that
blocked the node would hold a preempting request that long and then publish the unwanted goal. Here
the budget is set far beyond any decision, so only a prompt preemption or cancel can keep that goal from
being published; the seconds from the new request to the old episode's end are printed.
"""

from __future__ import annotations

import time
from dataclasses import replace

import pytest

from ros_harness import EXECUTOR, PLANNER, SIM, Probe, ProcessGroup

from prophec_msgs_py import messages, topics
from prophec_msgs_py.search import PARAMETER_MAXIMA, EpisodeState, Method, PlannerConfig, Scenario

HOUSE_SEED = 4
#: A budget no decision reaches (s): the heavy decision ends only when it is no longer wanted.
UNREACHED_BUDGET_S = 600.0
#: Seconds the heavy decision runs before the new request or cancel (it needs 14.5 s unbudgeted).
HEAVY_RUN_S = 2.0
STARTUP_TIMEOUT_S = 30.0
EPISODE_TIMEOUT_S = 90.0
MAXIMA = replace(PlannerConfig(seed=3), **{k: v for k, v in PARAMETER_MAXIMA.items() if k != "max_decisions"})


@pytest.fixture
def harness(harness: tuple[ProcessGroup, Probe]) -> tuple[ProcessGroup, Probe]:
    """The shared harness (conftest) with the suite started, the planner under ``UNREACHED_BUDGET_S``."""
    group, probe = harness
    group.start(SIM, "sim", params={"house_seed": HOUSE_SEED})
    group.start(EXECUTOR, "executor", params={"speed_mps": 0.0})
    group.start(PLANNER, "planner", params={"max_planning_s": UNREACHED_BUDGET_S})
    assert probe.wait_for_subscribers(topics.SEARCH_REQUEST, 3, STARTUP_TIMEOUT_S), group.logs()
    return harness


def _request(episode_id: str, config: PlannerConfig, method: Method = Method.PROPHEC_DOMAIN) -> messages.SearchRequest:
    return messages.SearchRequest(episode_id=episode_id, target="milk", method=method,
                                  scenario=Scenario.PARTIALLY_OBSERVED, planner=config)


def _start_heavy(probe: Probe, episode_id: str) -> None:
    probe.publish(topics.SEARCH_REQUEST, _request(episode_id, MAXIMA))
    # The planner has the graph (the sim answered) and is deciding; give the decision time to be in full swing.
    assert probe.spin_until(lambda: probe.of(topics.SCENE_GRAPH, messages.SceneGraphUpdate, episode_id),
                            STARTUP_TIMEOUT_S)
    probe.spin_for(HEAVY_RUN_S)


@pytest.mark.ros
def test_a_request_at_the_maxima_is_preempted_promptly(harness) -> None:
    group, probe = harness
    _start_heavy(probe, "heavy-1")
    sent = time.monotonic()
    probe.publish(topics.SEARCH_REQUEST, _request("light-1", PlannerConfig(seed=3), Method.GREEDY_DOMAIN))
    ended = probe.wait_for_episode("heavy-1", EPISODE_TIMEOUT_S)
    print(f"preempted {time.monotonic() - sent:.2f} s after the new request")
    assert ended is not None and ended.state is EpisodeState.PREEMPTED, group.logs()
    light = probe.wait_for_episode("light-1", EPISODE_TIMEOUT_S)
    assert light is not None and light.state is EpisodeState.FOUND, group.logs()
    assert not probe.of(topics.LEAF_GOAL, messages.LeafGoal, "heavy-1"), "the preempted decision was published"


@pytest.mark.ros
def test_a_request_at_the_maxima_is_cancelled_promptly(harness) -> None:
    group, probe = harness
    _start_heavy(probe, "heavy-2")
    sent = time.monotonic()
    probe.publish(topics.CANCEL_REQUEST, messages.CancelRequest(episode_id="heavy-2", requester="test"))
    ended = probe.wait_for_episode("heavy-2", EPISODE_TIMEOUT_S)
    print(f"cancelled {time.monotonic() - sent:.2f} s after the cancel request")
    assert ended is not None and ended.state is EpisodeState.FAILED and "cancelled" in ended.reason, group.logs()
    probe.publish(topics.SEARCH_REQUEST, _request("light-2", PlannerConfig(seed=3), Method.GREEDY_DOMAIN))
    light = probe.wait_for_episode("light-2", EPISODE_TIMEOUT_S)
    assert light is not None and light.state is EpisodeState.FOUND, group.logs()
    assert not probe.of(topics.LEAF_GOAL, messages.LeafGoal, "heavy-2"), "the cancelled decision was published"

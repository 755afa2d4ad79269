"""Goal re-sends on evidence of loss, not on a normal drive.

At 1 m/s a drive can last longer than ``goal_resend_s`` (5 s). The executor acknowledges each goal it
starts (``GoalAck``: path length and expected drive time) and the planner re-sends only when no
acknowledgement came within ``goal_resend_s``, or no observation within the expected drive time plus ``goal_resend_s``.
"""

from __future__ import annotations

from pathlib import Path

import pytest

from ros_harness import EXECUTOR, PLANNER, SIM, Probe, ProcessGroup, configure_ros_environment

from prophec_msgs_py import messages, topics
from prophec_msgs_py.search import EpisodeState, Method, PlannerConfig, Scenario

#: Generated house 7, book from the living room: the first drive is 8.45 m, longer than the 5 s
#: ``goal_resend_s`` at 1 m/s.
HOUSE_SEED = 7
DRIVE_SPEED_MPS = 1.0
STARTUP_TIMEOUT_S = 30.0
EPISODE_TIMEOUT_S = 120.0
RESEND_WARNING = "re-sending the goal"


@pytest.mark.ros
def test_a_normal_episode_at_1_mps_sends_each_goal_once(tmp_path: Path) -> None:
    configure_ros_environment()
    group = ProcessGroup(tmp_path / "logs")
    probe = Probe("probe_goal_resend")
    try:
        group.start(SIM, "sim", params={"house_seed": HOUSE_SEED})
        group.start(EXECUTOR, "executor", params={"speed_mps": DRIVE_SPEED_MPS})
        planner = group.start(PLANNER, "planner")
        assert probe.wait_for_subscribers(topics.SEARCH_REQUEST, 3, STARTUP_TIMEOUT_S), group.logs()
        probe.publish(topics.SEARCH_REQUEST, messages.SearchRequest(
            episode_id="resend-1", target="book", method=Method.GREEDY_DOMAIN,
            scenario=Scenario.PARTIALLY_OBSERVED, start_room="living_room0", planner=PlannerConfig(seed=3)))
        status = probe.wait_for_episode("resend-1", EPISODE_TIMEOUT_S)
        assert status is not None and status.state is EpisodeState.FOUND, group.logs()
        lengths = [o.path_length_m for o in probe.of(topics.OBSERVATION, messages.Observation, "resend-1")]
        assert max(lengths) / DRIVE_SPEED_MPS > 5.0, lengths  # a drive longer than goal_resend_s
        assert RESEND_WARNING not in planner.output(), planner.output()
        goals = probe.of(topics.LEAF_GOAL, messages.LeafGoal, "resend-1")
        assert len(goals) == status.decisions, [g.summary() for g in goals]
    finally:
        probe.close()
        group.close()

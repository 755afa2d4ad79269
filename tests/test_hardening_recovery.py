"""Hardening: killed processes and lossy links (node suite over DDS, real processes).

(A) The sim, planner or executor is SIGKILLed at a seeded point of an episode and restarted: the
episode completes with the decisions of the pure-Python runner (``prophec_sim.episode.runner.run_episode``);
a sim restarted with another house fails the episode with a clear reason instead of hanging.
(B) Episodes through ``prophec_sim.hardening.lossy_relay`` dropping 20 % of scene_graph, observation,
leaf_goal and arrival messages (seeded) complete with the runner's decisions, and the recovery
(snapshot requests, re-sent goals and arrivals) is visible. The long versions:
``python -m prophec_sim.hardening.kill_soak``.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest


from prophec_msgs_py import messages, topics
from prophec_msgs_py.search import EpisodeState, Method
from prophec_sim.hardening.kill_soak import (
    EPISODE_TIMEOUT_S,
    MODULES,
    ROLES,
    SoakSettings,
    SuiteRun,
    kill_campaign,
    kill_points,
    lossy_run,
)
from prophec_sim.hardening.lossy_relay import DropPolicy, RelayConfig, message_identity

#: Kill points per node in the short campaign, and their seed.
KILL_POINTS = 2
KILL_SEED = 5
#: Drop share and seed of the lossy-link test; episodes it runs.
DROP_SHARE = 0.2
DROP_SEED = 3
LOSSY_EPISODES = 2
#: Generated house of a wrongly configured restarted sim (it has the request's start room too).
OTHER_HOUSE_SEED = 8
#: Draws for the drop-share estimate, and its tolerance (about 5 standard deviations).
DRAWS = 4000
SHARE_TOLERANCE = 0.03


# -- the relay's drop policy (no ROS traffic) ------------------------------------------------------------


def _goal(planning_time_s: float, index: int = 1) -> str:
    return messages.encode(messages.LeafGoal(
        episode_id="e", decision_index=index, node_id="sofa0", position=(1.0, 2.0), method=Method.RANDOM,
        belief={"sofa0": 1.0}, planning_time_s=planning_time_s,
    ))


def test_drops_are_seeded_by_message_identity_not_by_timing() -> None:
    assert message_identity(_goal(0.1)) == message_identity(_goal(0.7))  # volatile fields do not count
    assert message_identity(_goal(0.1)) != message_identity(_goal(0.1, index=2))
    payloads = [_goal(0.0, i) for i in range(DRAWS)]
    first, second = DropPolicy(seed=11, share=DROP_SHARE), DropPolicy(seed=11, share=DROP_SHARE)
    a = [first.drop("leaf_goal", p) for p in payloads]
    b = [second.drop("leaf_goal", p) for p in reversed(payloads)][::-1]  # another order, same decisions
    assert a == b
    assert abs(np.mean(a) - DROP_SHARE) < SHARE_TOLERANCE
    other = DropPolicy(seed=12, share=DROP_SHARE)
    assert [other.drop("leaf_goal", p) for p in payloads] != a
    # A re-sent copy gets a fresh draw: some dropped first copies pass the second time.
    again = [first.drop("leaf_goal", p) for p in payloads]
    assert any(x and not y for x, y in zip(a, again))
    assert first.dropped["leaf_goal"] == sum(a) + sum(again)


def test_relay_config_rejects_bad_values() -> None:
    with pytest.raises(ValueError, match="drop_share"):
        RelayConfig(drop_share=1.0).validate()
    with pytest.raises(ValueError, match="no prophec topic 'scene'"):
        RelayConfig(topics="scene").validate()
    with pytest.raises(ValueError, match="loop"):
        RelayConfig(from_namespace="prophec").validate()
    assert RelayConfig().validate().suffixes() == ("scene_graph", "observation", "leaf_goal", "arrival")


def test_kill_points_are_seeded_and_spread_over_the_episode() -> None:
    points = kill_points(SoakSettings(), 20, seed=KILL_SEED)
    assert points == kill_points(SoakSettings(), 20, seed=KILL_SEED)
    assert len({p.decision for p in points}) > 1 and all(p.delay_s >= 0 for p in points)


# -- (A) killed processes ----------------------------------------------------------------------------------


@pytest.mark.ros
@pytest.mark.parametrize("role", ROLES)
def test_killed_node_is_restarted_and_the_episodes_match_the_runner(role: str, tmp_path: Path) -> None:
    campaign = kill_campaign(role, KILL_POINTS, KILL_SEED, tmp_path)
    print(f"\n{campaign.summary()}")
    assert campaign.kills == KILL_POINTS, [r.point for r in campaign.records]
    assert campaign.failures == []
    assert campaign.completed == campaign.equal == KILL_POINTS


@pytest.mark.ros
def test_sim_restarted_with_another_house_fails_the_episode_with_a_clear_reason(tmp_path: Path) -> None:
    settings = SoakSettings()
    run = SuiteRun(tmp_path / "logs", settings)
    try:
        run.start_all()
        request = settings.request("other-house")
        run.publish_request(request)
        assert run.monitor.spin_until(lambda: 1 in run.goals("other-house"), EPISODE_TIMEOUT_S), run.group.logs()
        run.kill("sim")
        run.nodes["sim"] = run.group.start(MODULES["sim"], "sim", params={"house_seed": OTHER_HOUSE_SEED})
        status = run.finish("other-house", EPISODE_TIMEOUT_S)
        assert status is not None, run.group.logs()
        assert status.state is EpisodeState.FAILED, status.summary()
        assert f"gen-{OTHER_HOUSE_SEED}" in status.reason and f"gen-{settings.house_seed}" in status.reason
        # The report travels on /prophec/errors, beside the status: it may still be queued here.
        planner_errors = run.monitor.wait_for_report(topics.PLANNER_NODE, lambda e: "house" in e.reason)
        assert any("house" in e.reason for e in planner_errors), planner_errors
        assert all(node.running for node in run.group.nodes[-3:]), run.group.logs()
    finally:
        run.close()


# -- (B) lossy links ------------------------------------------------------------------------------------


@pytest.mark.ros
def test_episodes_through_a_lossy_relay_match_the_runner(tmp_path: Path) -> None:
    result = lossy_run(DROP_SHARE, DROP_SEED, tmp_path, episodes=LOSSY_EPISODES)
    print(f"\n{result.summary()}")
    assert [problems for _, _, problems in result.episodes] == [[]] * LOSSY_EPISODES
    assert result.equal == LOSSY_EPISODES
    for suffix in ("scene_graph", "observation", "leaf_goal", "arrival"):
        dropped, relayed = result.relay_drops[suffix]
        assert dropped > 0 and relayed > dropped, result.relay_drops
    assert result.snapshot_requests > 0  # lost graph versions were noticed and asked for
    assert result.goal_resends > 0 and result.arrival_resends > 0

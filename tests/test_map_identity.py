"""A map belongs to a house and a sim instance.

A nav_msgs/OccupancyGrid that no household_sim's MapInfo announces must not become the executor's
floor plan (a 300 x 300 grid with a wall would turn "found at fridge0 after 3 decisions" into
"exhausted (2 goals unreachable)"), and a second household_sim on the domain is reported as such,
not as "sim restarted".
"""

from __future__ import annotations

from pathlib import Path

import pytest

from attack_scenario import SIM, forged_wall_grid, honest_outcome, search_request, start_suite
from ros_harness import Probe, ProcessGroup

from prophec_msgs_py import messages, topics
from prophec_msgs_py.ros.adapter import grid_to_msg
from prophec_msgs_py.search import EpisodeState

#: The second sim's house (a data-set file).
SECOND_HOUSE = "house_0042.json"
#: Bound on the second sim's start-up, discovery and the report that rejects it (s).
SECOND_SIM_TIMEOUT_S = 90.0
STARTUP_TIMEOUT_S = 30.0
EPISODE_TIMEOUT_S = 90.0
#: Bound on the executor's report of a grid that no MapInfo names (s).
REPORT_TIMEOUT_S = 15.0


def _search(probe: Probe, group: ProcessGroup, episode_id: str) -> messages.EpisodeStatus:
    probe.publish(topics.SEARCH_REQUEST, search_request(episode_id))
    status = probe.wait_for_episode(episode_id, EPISODE_TIMEOUT_S)
    assert status is not None, group.logs()
    return status


def _assert_honest(status: messages.EpisodeStatus, group: ProcessGroup) -> None:
    expected = honest_outcome()
    assert expected[0] is EpisodeState.FOUND  # the forged wall would make it unreachable: a test that can fail
    assert (status.state, status.found_at, status.decisions) == expected, (status.summary(), group.logs())


def _reports(probe: Probe, *words: str) -> list[str]:
    return [r.reason for r in probe.of(topics.ERRORS, messages.ErrorReport) if all(w in r.reason for w in words)]


@pytest.mark.ros
def test_a_forged_map_is_rejected_and_reported(harness) -> None:
    group, probe = harness
    start_suite(group, probe, 0.0, STARTUP_TIMEOUT_S)
    probe.publisher(topics.MAP).publish(grid_to_msg(forged_wall_grid()))
    assert probe.spin_until(lambda: _reports(probe, "map", "MapInfo"), REPORT_TIMEOUT_S), (
        [r.reason for r in probe.of(topics.ERRORS, messages.ErrorReport)], group.logs())
    _assert_honest(_search(probe, group, "forged-map-1"), group)


@pytest.mark.ros
@pytest.mark.dataset
def test_a_second_sim_is_rejected_named_and_leaves_no_map_behind(harness, dataset_dir: Path) -> None:
    group, probe = harness
    start_suite(group, probe, 0.0, STARTUP_TIMEOUT_S)
    _assert_honest(_search(probe, group, "second-sim-1"), group)
    second = group.start(SIM, "sim_second", params={"dataset_file": str(dataset_dir / SECOND_HOUSE)})
    # The second sim runs until its map is rejected by name (the event), then stops.
    probe.spin_until(lambda: _reports(probe, "second household_sim"), SECOND_SIM_TIMEOUT_S)
    second.stop()
    named = _reports(probe, "second household_sim")
    assert named, ([r.reason for r in probe.of(topics.ERRORS, messages.ErrorReport)], group.logs())
    assert all("house0042" in reason and "gen-4" in reason for reason in named), named
    assert not _reports(probe, "restarted"), _reports(probe, "restarted")
    _assert_honest(_search(probe, group, "second-sim-2"), group)

"""The monitor's ordering race behind a flaky hardening test (two rclpy contexts over real DDS).

A node publishes an ``ErrorReport`` and then the FAILED status that follows from it, on two topics.
When the monitor is too busy to spin until both samples wait for it (a loaded machine), it serves
its status subscription (created first) first, so ``spin_until(terminal status)`` returns with the
report still queued. ``SuiteMonitor.wait_for_report`` spins on until the report is taken.
"""

from __future__ import annotations

import time

import pytest

from prophec_msgs_py import messages, topics
from prophec_msgs_py.search import EpisodeState
from ros_harness import Probe, configure_ros_environment

#: Seconds for the two probes to match their publishers and subscriptions.
MATCH_TIMEOUT_S = 20.0
#: Seconds the monitor does not spin after both samples were sent (a busy monitor process).
BUSY_MONITOR_S = 1.0
#: Seconds to wait for the status and the report.
RECEIVE_TIMEOUT_S = 10.0
#: Matched subscriptions of each source publisher: the source probe's own and the monitor's.
OWN_AND_MONITOR = 2
EPISODE = "trailing-report"
REASON = "scene graph seq 1 from sim instance b (house gen-8) rejected: the episode's is sim instance a (house gen-0)"


@pytest.mark.ros
def test_a_report_queued_behind_its_status_is_still_waited_for() -> None:
    configure_ros_environment()
    source, monitor = Probe("prophec_trailing_source"), Probe("prophec_trailing_monitor")
    try:
        for topic in (topics.ERRORS, topics.EPISODE_STATUS):
            publisher = source.publisher(topic)
            matched = monitor.spin_until(lambda p=publisher: p.get_subscription_count() >= OWN_AND_MONITOR,
                                         MATCH_TIMEOUT_S)
            assert matched, f"monitor did not subscribe to {topic.name}"
        source.publish(topics.ERRORS, messages.ErrorReport.about(topics.PLANNER_NODE, topics.SCENE_GRAPH.name, REASON))
        source.publish(topics.EPISODE_STATUS, messages.EpisodeStatus(
            episode_id=EPISODE, state=EpisodeState.FAILED, reason=f"decision 1: {REASON}", decisions=1))
        time.sleep(BUSY_MONITOR_S)  # both samples now wait in the monitor's readers
        status = monitor.spin_until(lambda: monitor.terminal_status(EPISODE), RECEIVE_TIMEOUT_S)
        assert status is not None and status.state is EpisodeState.FAILED
        # The race: the status was served first, the report is still queued (what the flaky test read).
        assert monitor.reports_of(topics.PLANNER_NODE) == []
        reports = monitor.wait_for_report(topics.PLANNER_NODE, lambda r: "house" in r.reason, RECEIVE_TIMEOUT_S)
        assert [r.reason for r in reports] == [REASON]
    finally:
        monitor.close()
        source.close()

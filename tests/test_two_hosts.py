"""Two hosts: sim + planner in one network namespace, executor + monitor in another, over a veth.

Skips where it cannot run (not root, no iproute2, namespaces refused). The script
``python -m prophec_sim.hardening.two_hosts`` does the same and prints the figures.
"""

from __future__ import annotations

import os
import subprocess
from pathlib import Path

import pytest


@pytest.mark.ros
def test_one_episode_across_two_network_namespaces(tmp_path: Path) -> None:
    from ros_harness import configure_ros_environment

    from prophec_sim.hardening.two_hosts import TwoHostsUnavailable, check_available, run_two_hosts

    try:
        check_available()
    except TwoHostsUnavailable as exc:
        pytest.skip(f"two hosts: {exc}")
    configure_ros_environment()
    try:
        result = run_two_hosts(tmp_path, int(os.environ["ROS_DOMAIN_ID"]))
    except TwoHostsUnavailable as exc:
        pytest.skip(f"two hosts: {exc}")
    print("\n" + "\n".join(result.lines()))
    assert result.outcome is not None, result.host_logs
    assert result.outcome.correct, (result.outcome.mismatches, result.host_logs)
    assert result.crossed, result.bytes_delta
    assert not [p for p in result.problems if "leftover" in p or "failed" in p], result.problems
    assert not [p for p in result.problems if p.startswith("error report")], result.problems
    # Teardown removed both namespaces.
    listed = subprocess.run(["ip", "netns", "list"], capture_output=True, text=True, check=True).stdout
    assert f"prophec-{os.getpid() % 100_000}-" not in listed

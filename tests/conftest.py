"""Fixtures shared by the cross-package tests: the private ROS environment and a process group that
always ends the nodes it started."""

from __future__ import annotations

from collections.abc import Iterator
from pathlib import Path
from typing import Any

import pytest
from ros_harness import ProcessGroup, Probe, configure_ros_environment


@pytest.fixture(scope="module", autouse=True)
def ros_environment() -> None:
    """Private domain and loopback discovery for every process a test starts (idempotent; the test
    runner has usually set both already)."""
    configure_ros_environment()


@pytest.fixture
def group(tmp_path: Path, ros_environment: None) -> Iterator[ProcessGroup]:
    """A process group whose nodes are stopped (SIGINT, then SIGKILL) when the test ends."""
    processes = ProcessGroup(tmp_path / "logs")
    try:
        yield processes
    finally:
        processes.close()


@pytest.fixture
def harness(group: ProcessGroup, request: pytest.FixtureRequest) -> Iterator[tuple[ProcessGroup, Probe]]:
    """``group`` and a probe node (``probe_<module>``, the test module's name without ``test_``) that
    publishes and watches the suite's topics; the probe closes before the group stops the nodes."""
    probe = Probe("probe_" + request.module.__name__.rsplit(".", 1)[-1].removeprefix("test_"))
    try:
        yield group, probe
    finally:
        probe.close()


@pytest.fixture
def session(tmp_path: Path, request: pytest.FixtureRequest) -> Iterator[Any]:
    """The three nodes started as one ``hardening.long_run.SuiteSession`` and ready; its monitor is
    named by the test module's ``SESSION_MONITOR``."""
    from prophec_sim.hardening.long_run import SuiteSession

    s = SuiteSession(tmp_path / "logs", monitor_name=request.module.SESSION_MONITOR)
    try:
        s.start()
        assert s.wait_ready(), s.logs()
        yield s
    finally:
        s.close()

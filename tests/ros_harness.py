"""Test-side helpers for the multi-process ROS 2 tests (the machinery is ``prophec_sim.processes.group``
and ``prophec_sim.nodes.suite``)."""

from __future__ import annotations

import os

from prophec_msgs_py import topics
from prophec_sim.nodes.suite import SuiteMonitor, distinct_by_index
from prophec_sim.processes import node_specs
from prophec_sim.processes.group import NodeProcess, ProcessGroup, shm_clean

#: Fallback private domain when the test runner did not set one (the runner's range is 60..99).
FALLBACK_DOMAIN_BASE = 40
FALLBACK_DOMAIN_SPAN = 20

Probe = SuiteMonitor

#: The suite's node modules, as ``ProcessGroup.start`` runs them (``python -m``).
SIM = node_specs.SIM.module
EXECUTOR = node_specs.EXECUTOR.module
PLANNER = node_specs.PLANNER.module
#: The topics the suite's nodes publish: a recorder must hear a publisher on each before the request
#: goes out (the request's own publisher is the probe's, created when the request is sent: latched,
#: so a late match is harmless).
NODE_TOPICS = [t.resolved() for t in topics.ALL_TOPICS if t not in topics.USER_TOPICS]

__all__ = ["EXECUTOR", "NODE_TOPICS", "PLANNER", "SIM", "NodeProcess", "ProcessGroup", "Probe",
           "configure_ros_environment", "distinct_by_index", "shm_clean"]


def configure_ros_environment() -> None:
    """Private domain + loopback discovery for this process and its children (idempotent)."""
    os.environ.setdefault("ROS_DOMAIN_ID", str(FALLBACK_DOMAIN_BASE + os.getpid() % FALLBACK_DOMAIN_SPAN))
    os.environ.setdefault("ROS_AUTOMATIC_DISCOVERY_RANGE", "LOCALHOST")
    os.environ.pop("ROS_LOCALHOST_ONLY", None)

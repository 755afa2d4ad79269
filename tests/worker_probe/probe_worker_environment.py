"""Run by ``tests/test_run_tests.py`` through ``tools/run_tests.py`` on xdist workers (its name does
not match ``test_*.py``, so the suite itself never collects it): each test writes what its process
was given (worker id, ROS_DOMAIN_ID, ROS log folder, discovery range, whether the domain's lock is
held) to a JSON file in ``$PROPHEC_PROBE_OUT``."""

from __future__ import annotations

import fcntl
import json
import os
import tempfile
from pathlib import Path

import pytest

#: Probe tests: enough that xdist's load scheduling gives each of two workers some.
PROBES = 8
#: Where ``claim_domain`` keeps its lock files.
LOCK_DIR = Path(tempfile.gettempdir()) / "prophec-ros-domains"


def _domain_lock_held(domain: int) -> bool:
    """True when another open handle holds the domain's lock file (a second flock fails)."""
    with open(LOCK_DIR / f"domain-{domain}.lock", "w") as handle:
        try:
            fcntl.flock(handle, fcntl.LOCK_EX | fcntl.LOCK_NB)
        except BlockingIOError:
            return True
        fcntl.flock(handle, fcntl.LOCK_UN)
        return False


@pytest.mark.parametrize("index", range(PROBES))
def test_report_this_process(index: int) -> None:
    domain = int(os.environ["ROS_DOMAIN_ID"])
    record = {
        "worker": os.environ.get("PYTEST_XDIST_WORKER", ""),
        "pid": os.getpid(),
        "domain": domain,
        "log_dir": os.environ["ROS_LOG_DIR"],
        "discovery": os.environ.get("ROS_AUTOMATIC_DISCOVERY_RANGE", ""),
        "lock_held": _domain_lock_held(domain),
    }
    (Path(os.environ["PROPHEC_PROBE_OUT"]) / f"probe-{index}.json").write_text(json.dumps(record))

"""Private, loopback-only ROS 2 environments for demos, tests and evaluation runs (no rclpy here).

Why: concurrent runs on one host must never cross-talk, and nothing should leave loopback. Each run
holds a lock file for its ROS_DOMAIN_ID for as long as it lives; child processes inherit the
environment set here.
"""

from __future__ import annotations

import fcntl
import os
import tempfile
from pathlib import Path
from typing import IO

#: Domain ids handed out (Fast DDS maps 0..101 to valid ports on Linux; 0 is everybody's default).
DOMAIN_RANGE = range(60, 100)


class NoFreeDomain(RuntimeError):
    """Every domain id of ``DOMAIN_RANGE`` is held by another run on this host."""


def claim_domain(lock_dir: Path | None = None) -> tuple[int, IO[str]]:
    """Lock a free domain id; keep the returned handle open for as long as the domain is in use."""
    lock_dir = lock_dir or Path(tempfile.gettempdir()) / "prophec-ros-domains"
    lock_dir.mkdir(exist_ok=True)
    start = os.getpid() % len(DOMAIN_RANGE)
    for offset in range(len(DOMAIN_RANGE)):
        domain = DOMAIN_RANGE[(start + offset) % len(DOMAIN_RANGE)]
        handle = open(lock_dir / f"domain-{domain}.lock", "w")  # noqa: SIM115 (held by the caller)
        try:
            fcntl.flock(handle, fcntl.LOCK_EX | fcntl.LOCK_NB)
        except BlockingIOError:
            handle.close()
            continue
        return domain, handle
    raise NoFreeDomain(f"no free ROS_DOMAIN_ID in {DOMAIN_RANGE.start}..{DOMAIN_RANGE.stop - 1}")


def private_ros_environment(domain: int, log_dir: Path, env: dict[str, str] | None = None) -> dict[str, str]:
    """Set (in ``env``, default ``os.environ``) the domain, loopback discovery and a log folder."""
    target = os.environ if env is None else env
    log_dir.mkdir(parents=True, exist_ok=True)
    target["ROS_DOMAIN_ID"] = str(domain)
    target["ROS_AUTOMATIC_DISCOVERY_RANGE"] = "LOCALHOST"
    target["ROS_LOG_DIR"] = str(log_dir)
    target.pop("ROS_LOCALHOST_ONLY", None)
    return dict(target)

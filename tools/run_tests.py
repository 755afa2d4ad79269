"""Run the prophec test suite the way CI does.

Why a wrapper: every run gets its own ROS_DOMAIN_ID (held by a lock file, so concurrent runs on one
host never cross-talk), DDS discovery stays on loopback, ROS logs go to a temporary folder, and
pytest's exit code 5 ("no tests collected") counts as a failure.
"""

from __future__ import annotations

import fcntl
import os
import subprocess
import sys
import tempfile
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
#: Domain ids tried for the test run (Fast DDS maps 0..101 to valid ports on Linux).
DOMAIN_RANGE = range(60, 100)
PYTEST_NO_TESTS = 5


def claim_domain() -> tuple[int, object]:
    """Lock a domain id for the lifetime of this process."""
    lock_dir = Path(tempfile.gettempdir()) / "prophec-ros-domains"
    lock_dir.mkdir(exist_ok=True)
    start = os.getpid() % len(DOMAIN_RANGE)
    for offset in range(len(DOMAIN_RANGE)):
        domain = DOMAIN_RANGE[(start + offset) % len(DOMAIN_RANGE)]
        handle = open(lock_dir / f"domain-{domain}.lock", "w")  # noqa: SIM115 (held until exit)
        try:
            fcntl.flock(handle, fcntl.LOCK_EX | fcntl.LOCK_NB)
        except BlockingIOError:
            handle.close()
            continue
        return domain, handle
    raise SystemExit(f"no free ROS_DOMAIN_ID in {DOMAIN_RANGE.start}..{DOMAIN_RANGE.stop - 1}")


def main(argv: list[str]) -> int:
    domain, _lock = claim_domain()
    log_dir = tempfile.mkdtemp(prefix="prophec-ros-log-")
    env = dict(os.environ)
    env.update(
        ROS_DOMAIN_ID=str(domain),
        ROS_AUTOMATIC_DISCOVERY_RANGE="LOCALHOST",
        ROS_LOG_DIR=log_dir,
        PYTHONHASHSEED="0",
    )
    env.pop("ROS_LOCALHOST_ONLY", None)
    print(f"run_tests: ROS_DOMAIN_ID={domain}, discovery LOCALHOST, ROS logs in {log_dir}", flush=True)
    code = subprocess.call([sys.executable, "-m", "pytest", *argv], cwd=ROOT, env=env)
    if code == PYTEST_NO_TESTS:
        print("run_tests: pytest collected no tests: failing the run", flush=True)
        return 1
    return code


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))

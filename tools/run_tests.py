"""Run the prophec test suite the way CI does.

Why a wrapper: every run gets its own ROS_DOMAIN_ID (held by a lock file, so concurrent runs on one
host never cross-talk), DDS discovery stays on loopback, ROS logs go to a temporary folder, and
pytest's exit code 5 ("no tests collected") counts as a failure.
"""

from __future__ import annotations

import os
import subprocess
import sys
import tempfile
from pathlib import Path

from prophec_sim.nodes.ros_env import claim_domain, private_ros_environment

ROOT = Path(__file__).resolve().parent.parent
PYTEST_NO_TESTS = 5


def main(argv: list[str]) -> int:
    domain, _lock = claim_domain()
    log_dir = tempfile.mkdtemp(prefix="prophec-ros-log-")
    env = private_ros_environment(domain, Path(log_dir), dict(os.environ))
    env["PYTHONHASHSEED"] = "0"
    print(f"run_tests: ROS_DOMAIN_ID={domain}, discovery LOCALHOST, ROS logs in {log_dir}", flush=True)
    code = subprocess.call([sys.executable, "-m", "pytest", *argv], cwd=ROOT, env=env)
    if code == PYTEST_NO_TESTS:
        print("run_tests: pytest collected no tests: failing the run", flush=True)
        return 1
    return code


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))

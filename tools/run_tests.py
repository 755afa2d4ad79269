"""Run the prophec test suite the way CI does.

Why a wrapper: every run gets its own ROS_DOMAIN_ID (held by a lock file, so concurrent runs on one
host never cross-talk), DDS discovery stays on loopback, ROS logs go to a temporary folder, and
pytest's exit code 5 ("no tests collected") counts as a failure.

Tests run on parallel pytest-xdist workers (one per core, at most ``MAX_WORKERS``), a whole test file
per worker (``--dist loadfile``: a file's module fixtures are built once and its tests never race each
other). Each worker claims a ROS_DOMAIN_ID and a ROS log folder of its own (``conftest.py``).
``PROPHEC_TEST_WORKERS`` sets the worker count (0: one process, no xdist); naming ``-n``/``--numprocesses``,
``--dist`` or ``-p no:xdist`` on the command line leaves the choice to pytest.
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
#: Workers at most: each ROS test starts three or four node processes, so more workers than cores
#: only add contention (and every worker holds one of the 40 domain ids).
MAX_WORKERS = 4
#: Environment variable overriding the worker count.
WORKERS_VARIABLE = "PROPHEC_TEST_WORKERS"
#: Command-line options by which the caller takes over the xdist set-up.
XDIST_OPTIONS = ("-n", "--numprocesses", "--dist", "--maxprocesses")


class BadWorkerCount(ValueError):
    """``PROPHEC_TEST_WORKERS`` is not a whole number >= 0."""


def worker_count(env: dict[str, str], cores: int) -> int:
    """Workers to start: ``PROPHEC_TEST_WORKERS`` if set, else one per core up to ``MAX_WORKERS``."""
    text = env.get(WORKERS_VARIABLE, "").strip()
    if not text:
        return max(1, min(cores, MAX_WORKERS))
    if not text.isdigit():
        raise BadWorkerCount(f"{WORKERS_VARIABLE}={text!r}: expected a whole number >= 0 (0: no workers)")
    return int(text)


def caller_chose_xdist(argv: list[str]) -> bool:
    """True when the arguments already say how (or whether) to use xdist."""
    for index, arg in enumerate(argv):
        if arg.split("=", 1)[0] in XDIST_OPTIONS:
            return True
        if arg.startswith("-n") and (arg[2:].isdigit() or arg[2:] in ("auto", "logical")):  # -n2, -nauto
            return True
        if arg == "-p" and index + 1 < len(argv) and argv[index + 1] == "no:xdist":
            return True
        if arg == "-pno:xdist":
            return True
    return False


def xdist_arguments(argv: list[str], workers: int) -> list[str]:
    """The xdist options to add in front of ``argv`` (none when the caller chose or asked for 0/1)."""
    if caller_chose_xdist(argv) or workers <= 1:
        return []
    return ["-n", str(workers), "--dist", "loadfile"]


def main(argv: list[str]) -> int:
    try:
        workers = worker_count(dict(os.environ), len(os.sched_getaffinity(0)))
    except BadWorkerCount as exc:
        print(f"run_tests: {exc}", file=sys.stderr, flush=True)
        return 2
    domain, _lock = claim_domain()
    log_dir = tempfile.mkdtemp(prefix="prophec-ros-log-")
    env = private_ros_environment(domain, Path(log_dir), dict(os.environ))
    env["PYTHONHASHSEED"] = "0"
    extra = xdist_arguments(argv, workers)
    workers_text = f", {workers} workers each claiming a domain of its own" if extra else ""
    print(f"run_tests: ROS_DOMAIN_ID={domain}{workers_text}, discovery LOCALHOST, ROS logs in {log_dir}", flush=True)
    code = subprocess.call([sys.executable, "-m", "pytest", *extra, *argv], cwd=ROOT, env=env)
    if code == PYTEST_NO_TESTS:
        print("run_tests: pytest collected no tests: failing the run", flush=True)
        return 1
    return code


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))

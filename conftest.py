"""Shared pytest fixtures for every package's tests, and each test process's private ROS domain."""

from __future__ import annotations

import os
import shutil
import tempfile
from pathlib import Path
from typing import IO

import pytest
from prophec_sim.nodes.ros_env import claim_domain, private_ros_environment

ROOT = Path(__file__).resolve().parent
#: Set by pytest-xdist in each worker process (gw0, gw1, ...).
XDIST_WORKER_VARIABLE = "PYTEST_XDIST_WORKER"
#: The lock on this process's ROS domain, held until the process exits.
_DOMAIN_LOCK: list[IO[str]] = []


def pytest_configure(config: pytest.Config) -> None:
    """Give this test process a ROS_DOMAIN_ID and ROS log folder of its own, before any test module is
    imported. Why: xdist workers inherit the runner's domain, and two workers' nodes on one domain
    would hear each other (a test's probe would see the other worker's episodes). A worker always
    claims a fresh domain (lock file, as ``tools/run_tests.py`` does); a plain ``pytest`` run claims
    one only when ROS_DOMAIN_ID is unset."""
    worker = os.environ.get(XDIST_WORKER_VARIABLE)
    if worker is None and "ROS_DOMAIN_ID" in os.environ:
        return
    domain, lock = claim_domain()
    _DOMAIN_LOCK.append(lock)
    parent = os.environ.get("ROS_LOG_DIR") or tempfile.mkdtemp(prefix="prophec-ros-log-")
    log_dir = Path(parent) / worker if worker else Path(parent)
    private_ros_environment(domain, log_dir)
#: Where the shared data set sits beside a checkout (the CI clone gets a copy of shared/ beside it).
DEFAULT_DATASET_DIR = ROOT.parent / "shared" / "data" / "houses"


def dataset_path() -> Path:
    """The data-set folder: $PROPHEC_DATASET, else ../shared/data/houses beside the checkout."""
    return Path(os.environ.get("PROPHEC_DATASET", DEFAULT_DATASET_DIR))


@pytest.fixture(scope="session")
def dataset_dir() -> Path:
    path = dataset_path()
    if not (path / "house_0000.json").is_file():
        pytest.skip(f"data set not found at {path} (set PROPHEC_DATASET to its folder)")
    return path


@pytest.fixture
def private_dataset(dataset_dir: Path, tmp_path: Path) -> Path:
    """tmp_path/data holding house_0000 (JSON + PNG) copied from the data set: a data-set folder a
    test may corrupt, symlink or extend (nothing is ever written into the shared data set)."""
    folder = tmp_path / "data"
    folder.mkdir()
    for suffix in ("json", "png"):
        shutil.copyfile(dataset_dir / f"house_0000.{suffix}", folder / f"house_0000.{suffix}")
    return folder

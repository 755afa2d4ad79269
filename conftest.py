"""Shared pytest fixtures for every package's tests."""

from __future__ import annotations

import os
import shutil
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parent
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

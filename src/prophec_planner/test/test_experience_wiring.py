"""The planner node's experience parameters without ROS traffic: reset empties the store, read-only
never records, a store that cannot open is a configure error naming the path, and the parameter
rules (``PlannerNodeConfig.validate``)."""

from __future__ import annotations

from pathlib import Path
from typing import Any

import pytest

from prophec_msgs_py.ros.adapter import NodeConfigError
from prophec_planner.experience.sqlite_store import open_store
from prophec_planner.experience.store import ContainerCheck
from prophec_planner.nodes.config import PlannerNodeConfig
from prophec_planner.nodes.experience_wiring import ExperienceWiring


class _Logger:
    def __init__(self) -> None:
        self.lines: list[str] = []

    def info(self, message: str) -> None:
        self.lines.append(message)

    def error(self, message: str) -> None:
        self.lines.append(message)


class _Wired(ExperienceWiring):
    """The mixin with the two node calls it makes at configure."""

    def __init__(self) -> None:
        self.logger = _Logger()

    def get_logger(self) -> Any:
        return self.logger

    def get_name(self) -> str:
        return "planner"


def _one_episode(path: Path) -> None:
    with open_store(path) as store:
        seq = store.begin_episode("e0", "home0", "cup", 0.0)
        store.record_check(seq, ContainerCheck("table0", "kitchen", "table", (("cup", "cup0"),), 0.0))
        store.finish_episode(seq, "found", 1.0)


def test_reset_empties_the_store_and_read_only_keeps_it(tmp_path: Path) -> None:
    path = tmp_path / "experience.sqlite"
    _one_episode(path)
    kept = _Wired()
    kept._open_experience(str(path), read_only=True, reset=False)
    assert kept.experience is not None and kept.experience.read_only
    assert kept.experience.info().finished_episodes == 1 and "1 finished episodes" in kept.logger.lines[0]
    kept._shutdown_experience()
    emptied = _Wired()
    emptied._open_experience(str(path), read_only=False, reset=True)
    assert emptied.experience is not None and emptied.experience.info().finished_episodes == 0
    emptied._shutdown_experience()
    assert emptied.experience is None
    none = _Wired()
    none._open_experience("", read_only=False, reset=False)
    assert none.experience is None


def test_a_store_that_cannot_open_fails_configure_naming_the_path(tmp_path: Path) -> None:
    for path, read_only in ((tmp_path / "nowhere" / "x.sqlite", False), (tmp_path / "missing.sqlite", True)):
        with pytest.raises(NodeConfigError, match=f"planner: experience_store '{path}' cannot be opened"):
            _Wired()._open_experience(str(path), read_only=read_only, reset=False)
    broken = tmp_path / "broken.sqlite"
    broken.write_bytes(b"not a database, long enough to be read as one" * 40)
    with pytest.raises(NodeConfigError, match="broken.sqlite"):
        _Wired()._open_experience(str(broken), read_only=False, reset=False)


def test_the_experience_parameters_need_a_store_and_exclude_each_other(tmp_path: Path) -> None:
    store = str(tmp_path / "x.sqlite")
    assert PlannerNodeConfig(experience_store=store, experience_reset=True).validate()
    for bad in ({"experience_read_only": True}, {"experience_reset": True},
                {"experience_store": store, "experience_read_only": True, "experience_reset": True}):
        with pytest.raises(ValueError, match="experience_"):
            PlannerNodeConfig(**bad).validate()

"""``prophec_experience``: info, export (JSON and CSV) and reset of a store, and its refusals."""

from __future__ import annotations

import csv
import json
from pathlib import Path

import pytest

from prophec_planner.experience.cli import CSV_FIELDS, main
from prophec_planner.experience.sqlite_store import open_store
from prophec_planner.experience.store import ROOM_ITSELF, ContainerCheck, RoomEntry


@pytest.fixture
def store_path(tmp_path: Path) -> Path:
    path = tmp_path / "exp.sqlite"
    with open_store(path) as store:
        seq = store.begin_episode("e1", "house_0001", "cup", 0.0)
        store.record_room(seq, RoomEntry("kitchen0", "kitchen", ("table", "table"), 0.0))
        store.record_check(seq, ContainerCheck("kitchen0", "kitchen", ROOM_ITSELF, (), 0.0))
        store.record_check(seq, ContainerCheck("table0", "kitchen", "table", (("cup", "cup0"), ("book", "book1")), 1.0))
        store.finish_episode(seq, "found", 2.0)
        store.begin_episode("e2", "house_0002", "book", 3.0)  # left open: stored, not counted
    return path


def test_info_reports_episodes_counts_and_homes(store_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    assert main(["info", "--store", str(store_path)]) == 0
    info = json.loads(capsys.readouterr().out)
    assert (info["episodes"], info["finished_episodes"], info["checks"], info["rooms"]) == (2, 1, 2, 1)
    assert info["homes"] == ["house_0001", "house_0002"]
    assert {"room_class": "kitchen", "furniture_class": "table", "checks": 1} in info["most_checked_contexts"]


def test_export_writes_every_row_or_the_counts(store_path: Path, tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    assert main(["export", "--store", str(store_path)]) == 0
    rows = json.loads(capsys.readouterr().out)
    assert len(rows["episodes"]) == 2 and len(rows["check_objects"]) == 2
    out = tmp_path / "counts.csv"
    assert main(["export", "--store", str(store_path), "--format", "csv", "--out", str(out)]) == 0
    with out.open(encoding="utf-8") as handle:
        table = list(csv.reader(handle))
    assert tuple(table[0]) == CSV_FIELDS
    assert ["kitchen", "table", "cup", "1", "1"] in table[1:]
    assert ["kitchen", "", "cup", "0", "1"] in table[1:]


def test_reset_needs_confirmation(store_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    assert main(["reset", "--store", str(store_path)]) == 2
    assert "--yes" in capsys.readouterr().err
    with open_store(store_path, read_only=True) as store:
        assert store.info().episodes == 2
    assert main(["reset", "--store", str(store_path), "--yes"]) == 0
    with open_store(store_path, read_only=True) as store:
        assert store.info().episodes == 0


def test_bad_input_is_one_line(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    assert main(["reset", "--store", str(tmp_path / "none.sqlite"), "--yes"]) == 2
    assert "none.sqlite" in capsys.readouterr().err
    with pytest.raises(SystemExit) as exit_info:
        main(["export", "--store", str(tmp_path / "x"), "--format", "xml"])
    assert exit_info.value.code == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "xml" in err[0]

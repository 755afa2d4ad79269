"""The pure parts of the defences that hold without signing: clock skew, the finished-episode record,
the held floor plan of a sim instance (the topic-level attacks are in tests/test_unsigned_defences.py)."""

from __future__ import annotations

import sqlite3
from pathlib import Path

import numpy as np
import pytest

from prophec_msgs_py import messages
from prophec_msgs_py.episode_ids import NS_PER_S, RequestLedger, RequestOrder, Verdict, clock_skew_reason, \
    lagging_clock_reason
from prophec_msgs_py.episode_record import EpisodeRecord
from prophec_msgs_py.occupancy_grid import OccupancyGrid
from prophec_msgs_py.search import EpisodeState, Method, PlannerConfig, Scenario
from prophec_msgs_py.sim_identity import MapBook, blocks_held_plan, grid_digest

NOW_NS = 1_700_000_000_000_000_000
MAX_SKEW_S = 5.0
YEAR_S = 365 * 24 * 3600
GRID_CELLS = 10
GRID_RESOLUTION_M = 0.1


def _request(episode_id: str) -> messages.SearchRequest:
    return messages.SearchRequest(episode_id=episode_id, target="book", method=Method.GREEDY_DOMAIN,
                                  scenario=Scenario.PARTIALLY_OBSERVED, planner=PlannerConfig(seed=3))


def _status(episode_id: str, state: EpisodeState = EpisodeState.FOUND) -> messages.EpisodeStatus:
    return messages.EpisodeStatus(episode_id=episode_id, state=state, reason="book found at shelf0", decisions=2,
                                  found_at="shelf0", stamp_s=12.5)


@pytest.mark.parametrize(("offset_s", "rejected"), [(0.0, False), (MAX_SKEW_S - 0.5, False), (MAX_SKEW_S + 0.5, True),
                                                     (YEAR_S, True), (-YEAR_S, False)])
def test_only_a_stamp_further_ahead_than_the_skew_is_rejected_and_the_reason_names_it(offset_s, rejected) -> None:
    reason = clock_skew_reason("e1", NOW_NS + int(offset_s * NS_PER_S), NOW_NS, MAX_SKEW_S)
    assert bool(reason) is rejected
    if rejected:
        assert f"{offset_s:.3f} s ahead" in reason and "max_clock_skew_s = 5" in reason


def test_a_lagging_stamp_is_named_and_a_recent_one_is_not() -> None:
    assert "10.000 s behind" in lagging_clock_reason("e1", NOW_NS - 10 * NS_PER_S, NOW_NS, MAX_SKEW_S)
    assert lagging_clock_reason("e1", NOW_NS - NS_PER_S, NOW_NS, MAX_SKEW_S) == ""


def test_a_finished_id_is_a_repeat_and_other_ids_stay_new() -> None:
    ledger = RequestLedger()
    ledger.finish("done", "found: book found at shelf0")
    verdict, why = ledger.classify(_request("done"), RequestOrder(NOW_NS, "done"))
    assert verdict is Verdict.REPEAT and "already ended (found" in why
    assert ledger.classify(_request("fresh"), RequestOrder(NOW_NS, "fresh"))[0] is Verdict.NEW


def test_the_record_survives_a_reopen_and_refuses_a_second_terminal_status(tmp_path: Path) -> None:
    path = tmp_path / "sub" / "record.sqlite"
    record = EpisodeRecord(str(path))
    assert record.add(_status("e1"))
    assert not record.add(_status("e1", EpisodeState.PREEMPTED))
    record.close()
    again = EpisodeRecord(str(path))
    assert again.load() == [_status("e1")]
    assert not again.add(_status("e1", EpisodeState.PREEMPTED))
    again.close()


def test_the_record_skips_a_damaged_row_and_keeps_the_rest(tmp_path: Path) -> None:
    path = tmp_path / "record.sqlite"
    record = EpisodeRecord(str(path))
    record.add(_status("good"))
    record.close()
    with sqlite3.connect(path) as db:
        db.execute("INSERT INTO finished VALUES ('bad', '{not json', 1.0)")
    assert [s.episode_id for s in EpisodeRecord(str(path)).load()] == ["good"]


def test_a_record_without_a_file_remembers_this_process_only() -> None:
    record = EpisodeRecord("")
    assert record.add(_status("e1")) and not record.add(_status("e1"))
    assert EpisodeRecord("").load() == []
    with pytest.raises(ValueError, match="only a terminal status"):
        record.add(messages.EpisodeStatus(episode_id="e2", state=EpisodeState.SEARCHING, reason="", decisions=0,
                                          found_at=None, stamp_s=0.0))


def test_the_held_digest_is_the_announced_grid_once_it_arrived() -> None:
    book = MapBook()
    grid = OccupancyGrid(np.zeros((GRID_CELLS, GRID_CELLS), dtype=bool), GRID_RESOLUTION_M, (0.0, 0.0))
    digest = grid_digest(grid)
    book.add_info("sim@1", "gen-4", digest)
    assert book.held_digest("sim@1") is None  # announced, not received: nothing held yet
    book.add_grid(grid, 0.0)
    assert book.held_digest("sim@1") == digest
    assert book.held_digest("sim@2") is None


def _free(cells_x: int, cells_y: int, origin: tuple[float, float]) -> OccupancyGrid:
    return OccupancyGrid(np.zeros((cells_y, cells_x), dtype=bool), GRID_RESOLUTION_M, origin)


def test_a_plan_may_grow_by_any_offset_but_not_shrink_block_or_change_resolution() -> None:
    held = _free(GRID_CELLS, GRID_CELLS, (0.0, 0.0))
    assert blocks_held_plan(held, _free(GRID_CELLS + 5, GRID_CELLS + 3, (-0.37, -0.21))) == ""
    assert "outside" in blocks_held_plan(held, _free(GRID_CELLS - 1, GRID_CELLS, (0.0, 0.0)))
    wall = np.zeros((GRID_CELLS, GRID_CELLS), dtype=bool)
    wall[:, GRID_CELLS // 2] = True
    walled = OccupancyGrid(wall, GRID_RESOLUTION_M, (0.0, 0.0))
    assert f"{GRID_CELLS} cells free in the held plan are blocked" in blocks_held_plan(held, walled)
    finer = OccupancyGrid(np.zeros((2 * GRID_CELLS, 2 * GRID_CELLS), dtype=bool), GRID_RESOLUTION_M / 2, (0.0, 0.0))
    assert "resolution" in blocks_held_plan(held, finer)


def test_the_slow_reading_of_the_rule_agrees_cell_by_cell() -> None:
    """The readable twin: every free cell centre of the held plan, one at a time."""
    rng = np.random.default_rng(7)
    held = OccupancyGrid(rng.random((GRID_CELLS, GRID_CELLS)) < 0.3, GRID_RESOLUTION_M, (0.0, 0.0))
    for trial in range(20):
        new = OccupancyGrid(rng.random((GRID_CELLS + 2, GRID_CELLS + 2)) < 0.05, GRID_RESOLUTION_M,
                            (-GRID_RESOLUTION_M * rng.random(), -GRID_RESOLUTION_M * rng.random()))
        blocked = 0
        for row in range(held.height):
            for col in range(held.width):
                if held.occupied[row, col]:
                    continue
                x = held.origin[0] + (col + 0.5) * GRID_RESOLUTION_M
                y = held.origin[1] + (row + 0.5) * GRID_RESOLUTION_M
                blocked += bool(new.occupied[int((y - new.origin[1]) // GRID_RESOLUTION_M),
                                             int((x - new.origin[0]) // GRID_RESOLUTION_M)])
        why = blocks_held_plan(held, new)
        assert (why == "") == (blocked == 0), (trial, why, blocked)
        if blocked:
            assert why.startswith(f"{blocked} cells"), (trial, why)

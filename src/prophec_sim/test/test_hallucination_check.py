"""prophec_hallucination_check: exact likelihoods against sampling frequencies, the hidden truth, the
table, and bad input."""

from __future__ import annotations

from collections import Counter
from pathlib import Path

import numpy as np
import pytest

from prophec_msgs_py.completion_model import set_key
from prophec_msgs_py.search import HallucinationModel, PlannerConfig
from prophec_msgs_py.statistics import dataset_link_model
from prophec_planner.fitted_hallucination import fitted_tables, hallucinate_fitted
from prophec_planner.hallucination import HallucinationTables, hallucinate
from prophec_sim.evaluation import hallucination_check as check

#: Draws for the frequency checks; a probability p is matched within FREQUENCY_SIGMAS standard errors.
DRAWS = 6_000
FREQUENCY_SIGMAS = 4.5


def hidden(unseen: list[str], frontier_furniture: list[list[str]],
           unseen_furniture: list[list[str]] | None = None) -> check.Hidden:
    return check.Hidden(
        known_labels=["living_room", "bedroom", "dining_room"], frontier_labels=["bedroom", "dining_room"],
        frontier_positions=[(6.0, 0.0), (0.0, -6.0)], frontier_furniture=frontier_furniture,
        unseen_labels=unseen, unseen_furniture=unseen_furniture or [[] for _ in unseen], seen_centre=(0.0, 0.0), robot=(0.0, 0.0),
        target="book", true_container_m=5.0, explored_labels=["living_room"],
    )


def _within(p: float, hits: int, draws: int) -> bool:
    sigma = max((p * (1 - p) / draws) ** 0.5, 1.0 / draws)
    return abs(hits / draws - p) <= FREQUENCY_SIGMAS * sigma


@pytest.mark.parametrize("model", ["independent", "uniform", "fitted"])
def test_exact_likelihoods_match_the_samplers_frequencies(model: str) -> None:
    """The likelihood the check reports is the probability the sampler draws (unseen room multiset
    and the first frontier room's furniture set), so the table's log-likelihoods mean what they say."""
    link = dataset_link_model()
    tables = HallucinationTables(check.uniform_link_model(link) if model == "uniform" else link)
    config = PlannerConfig(hallucination_model=HallucinationModel.FITTED)
    probe = hidden([], [[], []])
    rows = np.array([tables.row(r) for r in probe.frontier_labels])
    positions = np.array(probe.frontier_positions)
    known = [tables.row(r) for r in probe.known_labels]
    rng = np.random.default_rng(7)
    unseen_counts: Counter = Counter()
    furniture_counts: Counter = Counter()
    compiled = fitted_tables(tables) if model == "fitted" else None
    for _ in range(DRAWS):
        if compiled is not None:
            c = hallucinate_fitted(compiled, rows, positions, known, config, rng, probe.seen_centre,
                                   explored_room_rows=[tables.row(r) for r in probe.explored_labels])
        else:
            c = hallucinate(tables, rows, positions, len(known), config, rng)
        labels = [tables.room_labels[r] for r in c.slot_row.tolist()]
        unseen_counts[tuple(sorted(labels[2:]))] += 1
        first = [tables.furniture_labels[col] for col, slot, room in
                 zip(c.furniture_col.tolist(), c.slot.tolist(), c.is_room.tolist()) if not room and slot == 0]
        furniture_counts[set_key(first)] += 1
    for unseen, hits in unseen_counts.most_common(4):
        truth = hidden(list(unseen), [[], []])
        p = (check._fitted_unseen_p(link, truth, config) if model == "fitted"
             else check._independent_unseen_p(tables, truth, config))
        assert _within(p, hits, DRAWS), (model, unseen, p, hits / DRAWS)
    for key, hits in furniture_counts.most_common(4):
        pieces = key.split("+") if key else []
        p = (check._fitted_furniture_p(link, "bedroom", pieces, config.max_furniture_per_room) if model == "fitted"
             else check._independent_furniture_p(tables, "bedroom", pieces, config.max_furniture_per_room))
        assert _within(p, hits, DRAWS), (model, key, p, hits / DRAWS)


def test_impossible_structures_get_floored_factors() -> None:
    link = dataset_link_model()
    tables = HallucinationTables(link)
    config = PlannerConfig()
    # Two fridges in a bedroom: the fitted sets never hold it.
    kitchen = [["counter_top", "cupboard", "drawers", "fridge", "sink"]]
    truth = hidden(["kitchen"], [["fridge", "fridge"], ["chair", "table"]], kitchen)
    ll, floored = check.log_likelihood("fitted", tables, truth, config)
    assert floored == 1 and ll <= np.log(check.PROBABILITY_FLOOR)
    plausible = hidden(["kitchen"], [["bed", "nightstand"], ["chair", "table"]], kitchen)
    ll_plausible, floored_plausible = check.log_likelihood("fitted", tables, plausible, config)
    assert floored_plausible == 0 and ll_plausible > ll


@pytest.mark.dataset
def test_the_check_prints_the_table_and_writes_it(dataset_dir: Path, tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    out = tmp_path / "check.md"
    code = check.main(["--dataset", str(dataset_dir), "--split", "tuning", "--problems", "6", "--completions", "3",
                       "--out", str(out)])
    assert code == 0
    printed = capsys.readouterr().out
    written = out.read_text(encoding="utf-8")
    assert printed in written and "Command: `prophec_hallucination_check --dataset" in written
    for title in ("hidden rooms holding two pieces of one type", "log-likelihood of the hidden structure",
                  "share of unseen rooms: kitchen"):
        assert title in printed
    duplicates = next(line for line in printed.splitlines() if line.startswith("| hidden rooms holding two"))
    cells = [c.strip() for c in duplicates.split("|")[1:-1]]
    assert cells[3] == "0.000"  # fitted: the data's furniture sets never repeat a type
    header = next(line for line in printed.splitlines() if line.startswith("| figure"))
    assert [c.strip() for c in header.split("|")[1:-1]][-1] == "`fitted_map`"
    off = next(line for line in printed.splitlines() if line.startswith("| target: imagined containers off the free"))
    off_cells = [c.strip() for c in off.split("|")[1:-1]]
    assert off_cells[-1] == "0.000"  # on the map every imagined container stands on free floor
    assert float(off_cells[3]) > 0.0  # without it some land on walls or outside the house


@pytest.mark.parametrize("argv, fragment", [
    (["--dataset", "/nonexistent/houses"], "is not a folder"),
    (["--dataset", ".", "--problems", "0"], "must be whole numbers >= 1"),
])
def test_bad_input_prints_one_line_and_exits_2(argv: list[str], fragment: str, capsys: pytest.CaptureFixture[str]) -> None:
    assert check.main(argv) == 2
    err = capsys.readouterr().err
    assert fragment in err and err.count("\n") == 1 and "Traceback" not in err

"""The learning evaluation: its seeded draws, object moves, statistics, and a small run end to end
(stores that grow, the report, resumption)."""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import pytest

from prophec_msgs_py.scene_graph import NodeClass
from prophec_sim.evaluation import learning_cli, learning_problems as lp, learning_runs, learning_summary as ls
from prophec_sim.evaluation.problems import HouseSource, TargetPlacement, draw_in_house, target_containers

SOURCE = HouseSource(pool=6)
PNG_MAGIC = b"\x89PNG\r\n\x1a\n"


def test_one_problem_per_house_whatever_the_order() -> None:
    refs = SOURCE.refs()
    orders = lp.visit_orders(refs, 3, seed=2)
    assert all(sorted(o) == sorted(refs) for o in orders) and len(set(orders)) == 3
    assert lp.visit_orders(refs, 2, seed=2) == orders[:2]  # more orders keep the first ones
    house = SOURCE.load(refs[1])
    spec = lp.house_problem(house, refs[1], seed=2)
    assert spec == lp.house_problem(house, refs[1], seed=2) and spec.problem_id == "a0001"
    assert spec.target in house.object_types() and target_containers(house.graph, spec.target)
    rng = np.random.default_rng(0)
    drawn = draw_in_house(house, rng, TargetPlacement.FURNITURE, frozenset(house.object_types()))
    assert drawn is None  # every type excluded: no target to draw


def test_a_home_gets_distinct_targets_drawn_on_its_layout() -> None:
    ref = SOURCE.refs()[0]
    house = SOURCE.load(ref)
    specs = lp.home_problems(house, ref, 3, seed=1)
    assert len({s.target for s in specs}) == 3 and [s.index for s in specs] == [0, 1, 2]
    assert len({s.seed for s in specs}) == 3
    eligible = lp.eligible_homes(SOURCE, SOURCE.refs(), 3, seed=1)
    assert ref in eligible
    with pytest.raises(ValueError, match="homes"):
        lp.within_homes(eligible, len(eligible) + 1, seed=1)


def test_moves_are_coupled_across_probabilities_and_land_where_the_statistics_allow() -> None:
    from prophec_planner.priors import domain_probabilities

    ref = SOURCE.refs()[2]
    house = SOURCE.load(ref)
    model = SOURCE.link_model_of(house)
    assert lp.move_objects(house, model, 0.0, 4, ref, 1) == (house, [])
    few = lp.move_objects(house, model, 0.2, 4, ref, 1)[1]
    moved_house, many = lp.move_objects(house, model, 0.8, 4, ref, 1)
    assert {m.object_id for m in few} <= {m.object_id for m in many} and many
    graph = moved_house.graph
    for move in many:
        assert move.destination != move.source
        assert graph.parent(move.object_id) == move.destination
        assert graph.node(move.destination).node_class is NodeClass.FURNITURE
        assert domain_probabilities(house.graph, [move.destination], move.label, model)[0] > 0
        assert graph.node(move.object_id).position == graph.node(move.destination).position
    assert len(graph.of_class(NodeClass.OBJECT)) == len(house.graph.of_class(NodeClass.OBJECT))
    assert lp.move_objects(house, model, 0.8, 4, ref, 1)[1] == many  # seeded


def _row(order: int, position: int, metres: float, problem: str, method: str = "m", found: bool = True) -> dict:
    return {"study": "across", "order": order, "position": position, "scenario": "s", "method": method,
            "problem_id": problem, "found": found, "astar_m": metres}


def test_the_curve_averages_bins_per_order_and_the_headline_pairs_houses() -> None:
    rows = [_row(0, 0, 10.0, "a"), _row(0, 1, 20.0, "b"), _row(1, 0, 30.0, "b"), _row(1, 1, 5.0, "a", found=False)]
    rng = np.random.default_rng(0)
    (point,) = ls.across_curve(rows, "s", "m", rng, bin_size=2, resamples=50)
    assert point.estimate.mean == pytest.approx((15.0 + 30.0) / 2) and point.estimate.n == 2
    ref = [_row(-1, -1, 8.0, "a", "r"), _row(-1, -1, 16.0, "b", "r")]
    h = ls.across_headline(rows + ref, "s", "m", "r", rng, after=1, resamples=50)
    assert h.units == 1 and h.method_m == 20.0 and h.reference_m == 16.0  # "a" at position 1 was not found
    assert h.ratio.mean == pytest.approx(20.0 / 16.0) and h.difference.mean == pytest.approx(4.0)


def test_the_within_headline_sums_the_late_searches_of_complete_homes() -> None:
    pairs = {("h1", k): (float(k), 2.0 * k) for k in range(1, 11)}
    pairs.update({("h2", k): (1.0, 1.0) for k in range(1, 11)})
    pairs[("h3", 5)] = (1.0, math.nan)  # incomplete: left out
    h = ls.within_headline(pairs, "m", "r", "s", np.random.default_rng(0), (5, 10), 50)
    assert h.units == 2
    assert h.ratio.mean == pytest.approx((45.0 + 6.0) / (90.0 + 6.0))


def test_a_small_run_grows_its_stores_writes_the_report_and_resumes(tmp_path: Path) -> None:
    from prophec_planner.experience.sqlite_store import open_store

    out = tmp_path / "learn"
    argv = ["--study", "across", "--house-pool", "3", "--orders", "2", "--learners", "prophec_plus_exp_uniform",
            "--zero-shot", "greedy_domain", "--headline", "prophec_plus_exp_uniform,greedy_domain",
            "--scenarios", "fully_known", "--bootstrap-resamples", "50", "--out", str(out), "--no-progress"]
    assert learning_cli.main(argv) == 0
    sequences = sorted((out / learning_runs.SEQUENCES_DIR).glob("*.csv"))
    assert len(sequences) == 3  # one zero-shot, two orders
    rows = [r for path in sequences for r in learning_runs.read_rows(path)]
    learner = [r for r in rows if r["method"] == "prophec_plus_exp_uniform"]
    assert sorted(r["store_episodes"] for r in learner) == [0, 0, 1, 1, 2, 2]  # the store grows per order
    for store_file in (out / learning_runs.STORES_DIR).glob("*.sqlite"):
        with open_store(store_file, read_only=True) as store:
            assert store.info().finished_episodes == 3
    assert (out / "learning_across_homes.png").read_bytes().startswith(PNG_MAGIC)
    text = (out / "learning_across_homes.md").read_text(encoding="utf-8")
    assert "| fully_known | prophec_plus_exp_uniform | greedy_domain |" in text
    before = [p.read_bytes() for p in sequences]
    assert learning_cli.main(argv) == 0  # resumed: every sequence is there, none runs again
    assert [p.read_bytes() for p in sorted((out / learning_runs.SEQUENCES_DIR).glob("*.csv"))] == before


def test_a_small_within_home_run_pairs_each_search_with_nothing_learnt(tmp_path: Path) -> None:
    out = tmp_path / "within"
    argv = ["--study", "within", "--house-pool", "4", "--homes", "1", "--searches", "3", "--move-p", "0.5",
            "--within", "prophec_plus_exp_uniform,greedy_domain", "--scenarios", "partially_observed",
            "--bootstrap-resamples", "50", "--out", str(out), "--no-progress"]
    assert learning_cli.main(argv) == 0
    (path,) = (out / learning_runs.SEQUENCES_DIR).glob("*.csv")
    rows = learning_runs.read_rows(path)
    assert [r["position"] for r in rows] == [1, 1, 2, 2, 3, 3]
    assert [r["method"] for r in rows[:2]] == ["prophec_plus_exp_uniform", "greedy_domain"]
    assert all(a["problem_id"] == b["problem_id"] for a, b in zip(rows[::2], rows[1::2]))
    assert rows[0]["moved"] == 0 and [r["store_episodes"] for r in rows[::2]] == [0, 1, 2]
    assert (out / "learning_within_home.png").read_bytes().startswith(PNG_MAGIC)


def test_the_episode_cli_records_into_its_store_and_a_bad_store_is_one_line(tmp_path: Path, capsys) -> None:
    from prophec_planner.experience.sqlite_store import open_store
    from prophec_sim.episode import cli

    store = tmp_path / "robot.sqlite"
    argv = ["--house-seed", "7", "--target", "book", "--method", "prophec_plus_exp_uniform",
            "--experience-store", str(store)]
    assert cli.main(argv) == 0 and cli.main(argv) == 0
    with open_store(store, read_only=True) as opened:
        info = opened.info()
    assert info.finished_episodes == 2 and info.homes == ("gen-7",)
    capsys.readouterr()
    assert cli.main(argv[:-1] + [str(tmp_path / "nowhere" / "robot.sqlite")]) == 2
    lines = capsys.readouterr().err.strip().splitlines()
    assert len(lines) == 1 and "nowhere" in lines[0], lines

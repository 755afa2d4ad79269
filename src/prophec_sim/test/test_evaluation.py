"""The evaluation harness: problem sampling, statistics, bounds on real problems, resumption, end to end."""

from __future__ import annotations

import csv
import json
import math
from dataclasses import replace
from pathlib import Path

import numpy as np
import pytest

from prophec_msgs_py.scene_graph import NodeClass
from prophec_msgs_py.search import Method, PlannerConfig, Scenario
from prophec_sim.evaluation import cli, harness, problems, results, summary, tasks, via_ros
from prophec_sim.evaluation.bounds import brute_force_bound, optimal_expected_distance

FAST_METHODS = (Method.RANDOM, Method.GREEDY_DOMAIN)
SOURCE = problems.HouseSource(pool=40)
PNG_MAGIC = b"\x89PNG\r\n\x1a\n"


def options(out: Path, **changes: object) -> harness.EvaluationOptions:
    base = harness.EvaluationOptions(
        out_dir=out, problems=2, floor_problems=0, methods=FAST_METHODS, source=SOURCE, seed=5, workers=1,
        bootstrap_resamples=200, progress=False,
    )
    return replace(base, **changes)


def read_csv(path: Path) -> list[dict[str, str]]:
    with path.open(newline="", encoding="utf-8") as handle:
        return list(csv.DictReader(handle))


# -- problems ------------------------------------------------------------------------------------------


def test_problem_sampling_is_deterministic_and_prefix_stable() -> None:
    five = problems.sample_problems(SOURCE, 5, seed=3)
    assert five == problems.sample_problems(SOURCE, 5, seed=3)
    assert problems.sample_problems(SOURCE, 3, seed=3) == five[:3]  # extending a run keeps its problems
    assert problems.sample_problems(SOURCE, 5, seed=4) != five
    assert [p.problem_id for p in five] == ["p0000", "p0001", "p0002", "p0003", "p0004"]
    assert len({p.seed for p in five}) == 5 and all(0 <= p.seed < 2**63 for p in five)


def test_sampled_targets_are_present_but_not_visible_at_the_start() -> None:
    houses = problems._HouseCache(SOURCE)
    for spec in problems.sample_problems(SOURCE, 8, seed=11):
        house = houses.get(spec.house_ref)
        graph = house.graph
        assert house.id == spec.house_id
        assert graph.node(spec.start_room).node_class is NodeClass.ROOM
        assert spec.target in house.object_types()
        in_start_room = {graph.node(c).label for c in graph.children(spec.start_room)}
        assert spec.target not in in_start_room
        assert problems.target_containers(graph, spec.target)


def test_dataset_source_samples_dataset_houses(dataset_dir: Path) -> None:
    source = problems.HouseSource(dataset_dir)
    specs = problems.sample_problems(source, 2, seed=0)
    assert all(s.house_ref.startswith("house_") and s.house_ref.endswith(".json") for s in specs)
    assert specs == problems.sample_problems(source, 2, seed=0)


def test_paper_draw_targets_objects_on_furniture_and_floor_problems_objects_on_the_floor(dataset_dir: Path) -> None:
    source = problems.HouseSource(dataset_dir)
    houses = problems._HouseCache(source)
    draws = {
        placement: problems.sample_problems(source, 30, seed=0, placement=placement)
        for placement in problems.TargetPlacement
    }
    for placement, specs in draws.items():
        for spec in specs:
            graph = houses.get(spec.house_ref).graph
            holders = {graph.node(c).node_class for c in problems.target_containers(graph, spec.target)}
            wanted = NodeClass.FURNITURE if placement is problems.TargetPlacement.FURNITURE else NodeClass.ROOM
            assert wanted in holders, (spec, holders)
            assert spec.placement == placement.value
    assert [s.problem_id for s in draws[problems.TargetPlacement.FLOOR][:2]] == ["f0000", "f0001"]
    # the two draws are separate streams: floor problems do not shift the paper problems
    assert problems.sample_problems(source, 5, seed=0) == draws[problems.TargetPlacement.FURNITURE][:5]


def test_dataset_splits_are_disjoint_and_the_test_split_is_the_default(dataset_dir: Path) -> None:
    from prophec_msgs_py.dataset import Split, house_number

    test, tuning = problems.HouseSource(dataset_dir), problems.HouseSource(dataset_dir, split=Split.TUNING)
    assert test.split is Split.TEST
    test_numbers = {house_number(ref) for ref in test.refs()}
    tuning_numbers = {house_number(ref) for ref in tuning.refs()}
    assert min(test_numbers) == 500 and max(test_numbers) == 699 and len(test_numbers) == 200
    assert min(tuning_numbers) == 0 and max(tuning_numbers) == 499 and len(tuning_numbers) == 500
    for spec in problems.sample_problems(test, 20, seed=0):
        assert 500 <= house_number(spec.house_ref) <= 699
    # a test-split source refuses a tuning house (a resumed CSV naming one cannot slip in)
    with pytest.raises(problems.EvaluationError, match="not in the test"):
        test.load("house_0007.json")
    assert "test (houses 500..699)" in test.split_label
    assert test.describe()["split"] == "test" and tuning.describe()["split"] == "tuning"


def test_dataset_houses_use_the_fitted_link_model_and_generated_houses_the_tables(dataset_dir: Path) -> None:
    from prophec_msgs_py.household_tables import default_link_model
    from prophec_msgs_py.statistics import dataset_link_model, dataset_link_model_path

    dataset = problems.HouseSource(dataset_dir)
    assert dataset.link_model() is dataset_link_model() and dataset.link_model() is not default_link_model()
    assert dataset.link_model_file() == str(dataset_link_model_path())
    assert SOURCE.link_model() is default_link_model() and SOURCE.link_model_file() == ""
    assert "tuning" in dataset.describe()["link_model"]  # a resumed run with another model is refused
    tables = problems.HouseSource(dataset_dir, household_tables=True)
    assert tables.link_model() is default_link_model() and tables.link_model_file() == ""
    assert tables.describe() != dataset.describe()
    tasks.init_worker(dataset, PlannerConfig(), 14, ["greedy_domain"], 30)
    assert tasks._STATE is not None and tasks._STATE.link_model is dataset_link_model()


def test_split_of_a_folder_without_its_houses_is_named(private_dataset: Path) -> None:
    # the private copy holds only house_0000 (tuning split): the test split is empty
    with pytest.raises(problems.EvaluationError, match="no house of the test"):
        problems.HouseSource(private_dataset).refs()
    with pytest.raises(problems.EvaluationError, match="split"):
        problems.HouseSource(private_dataset, split="validation")


def test_bad_options_are_named() -> None:
    with pytest.raises(problems.EvaluationError, match="workers"):
        harness.EvaluationOptions(workers=0).validate()
    with pytest.raises(problems.EvaluationError, match="bound max leaves"):
        harness.EvaluationOptions(bound_max_leaves=40).validate()
    with pytest.raises(problems.EvaluationError, match="house pool"):
        problems.HouseSource(pool=0)


# -- statistics ---------------------------------------------------------------------------------------


def test_bootstrap_interval_contains_the_mean_and_is_seeded() -> None:
    values = np.random.default_rng(0).exponential(3.0, size=60)
    first = summary.bootstrap_mean(values, np.random.default_rng(1), resamples=500)
    again = summary.bootstrap_mean(values, np.random.default_rng(1), resamples=500)
    assert first == again
    assert first.low < first.mean < first.high
    assert first.mean == pytest.approx(values.mean())
    assert first.n == 60
    # non-finite values are left out; nothing left gives n = 0 and "n/a"
    assert summary.bootstrap_mean([1.0, math.nan, 3.0], np.random.default_rng(0), 100).mean == 2.0
    empty = summary.bootstrap_mean([math.nan], np.random.default_rng(0), 100)
    assert empty.n == 0 and empty.text() == "n/a"
    constant = summary.bootstrap_mean([2.0] * 5, np.random.default_rng(0), 100)
    assert (constant.low, constant.mean, constant.high) == (2.0, 2.0, 2.0)


def synthetic_row(found: bool, steps: int, method: str = "random", times: str = "1.0;3.0") -> dict[str, object]:
    row = {name: 0.0 for name in results.CSV_FIELDS}
    row.update(
        problem_id="p0000", scenario="fully_known", method=method, found=found, leaf_steps=steps,
        astar_m=2.0 * steps, ratio_oracle_astar=float(steps), ratio_bound=math.nan, ratio_order_bound=1.5,
        bound_lower_m=1.0, order_expected_m=1.5, planning_ms=times,
    )
    return row


def test_summary_success_rate_and_decision_times() -> None:
    rows = [synthetic_row(True, 2), synthetic_row(True, 4), synthetic_row(False, 9), synthetic_row(True, 6)]
    (cell,) = summary.summarise(rows, seed=0, resamples=300)
    assert cell.episodes == 4
    assert cell.success.mean == pytest.approx(0.75)
    assert cell.leaf_steps.mean == pytest.approx(4.0)  # found episodes only
    assert cell.median_leaf_steps == 4.0
    assert cell.distance_m.mean == pytest.approx(8.0)
    assert cell.ratio_bound.n == 0
    assert cell.decision_median_ms == 2.0
    assert cell.bound_violations == 0 and cell.bound_checked == 4
    text = summary.markdown_summary([cell], {"note": "x"}, 300)
    assert "| random | 4 | 75.0 [" in text and "## fully_known" in text


# -- bounds on real problems -----------------------------------------------------------------------


def test_layout_bound_matches_brute_force_on_a_small_leaf_subset() -> None:
    from prophec_planner.priors import make_prior

    spec = problems.sample_problems(SOURCE, 1, seed=2)[0]
    house = SOURCE.load(spec.house_ref)
    bound = tasks.layout_bound(house, spec, make_prior("domain"), temperature=1.0, max_leaves=14)
    assert bound.belief.sum() == pytest.approx(1.0)
    assert spec.start_room not in bound.leaves
    assert bound.interval.lower_m <= bound.interval.upper_m
    # the 6 most likely leaves, renormalised, solved both ways
    top = np.sort(np.argsort(-bound.belief)[:6])
    b = bound.belief[top] / bound.belief[top].sum()
    sub = bound.leaf_m[np.ix_(top, top)]
    assert optimal_expected_distance(b, bound.start_m[top], sub).expected_m == pytest.approx(
        brute_force_bound(b, bound.start_m[top], sub).expected_m
    )
    # any visiting order costs at least the lower bound
    for visited in ([], list(bound.leaves[:3]), list(reversed(bound.leaves))):
        assert bound.interval.lower_m <= bound.order_expected_m(visited) + 1e-9


# -- runs -----------------------------------------------------------------------------------------------


def test_end_to_end_tiny_run_writes_csv_markdown_and_figures(tmp_path: Path) -> None:
    out = tmp_path / "eval"
    status = cli.main([
        "--out", str(out), "--problems", "2", "--floor-problems", "1", "--methods", "random,greedy_domain", "--workers", "1",
        "--house-pool", "40", "--seed", "5", "--no-progress", "--bootstrap-resamples", "200",
    ])
    assert status == 0
    rows = read_csv(out / results.EPISODES_CSV)
    assert len(rows) == (2 + 1) * 2 * 2
    assert {(r["scenario"], r["method"]) for r in rows} == {
        (s.value, m.value) for s in Scenario for m in FAST_METHODS
    }
    specs = {r["problem_id"]: (r["house"], r["start_room"], r["target"], r["seed"]) for r in rows}
    assert sorted(specs) == ["f0000", "p0000", "p0001"]  # every method and scenario solved the same problems
    assert {r["problem_id"][0] + r["placement"] for r in rows} == {"pfurniture", "ffloor"}
    for row in rows:
        parsed = results.parse_row(row)
        assert parsed["found"] and parsed["leaf_steps"] >= 1
        assert parsed["astar_m"] >= parsed["oracle_astar_m"] - 1e-9
        assert parsed["graph_m"] >= parsed["oracle_graph_m"] - 1e-9
        assert len(parsed["leaves_visited"].split(";")) == parsed["leaf_steps"]
        # the DP never exceeds the expected cost of the method's realised order
        assert parsed["bound_lower_m"] <= parsed["order_expected_m"] + 1e-9
    summary_text = (out / summary.SUMMARY_MD).read_text(encoding="utf-8")
    assert "## fully_known" in summary_text and "## partially_observed" in summary_text
    assert "| greedy_domain | 2 |" in summary_text  # the paper table holds the two furniture problems
    assert "### fully_known: targets lying on a room's floor" in summary_text
    assert json.loads((out / summary.SUMMARY_JSON).read_text())["floor_cells"][0]["episodes"] == 1
    assert json.loads((out / summary.SUMMARY_JSON).read_text())["cells"]
    for scenario in Scenario:
        for name in (f"leaf_steps_hist_{scenario.value}.png", f"steps_vs_distance_{scenario.value}.png"):
            assert (out / name).read_bytes()[:8] == PNG_MAGIC
    manifest = json.loads((out / harness.MANIFEST_JSON).read_text())
    assert manifest["seed"] == 5 and manifest["planner"]["horizon"] == PlannerConfig().horizon


def test_interrupted_run_resumes_without_duplicates_and_same_results(tmp_path: Path) -> None:
    reference = harness.run_evaluation(options(tmp_path / "reference"))
    assert reference.ran == 8 and not reference.errors

    out = tmp_path / "resumed"
    harness.run_evaluation(options(out))
    csv_path = out / results.EPISODES_CSV
    lines = csv_path.read_text(encoding="utf-8").splitlines(keepends=True)
    # an interruption: the last three rows never written, the one before half written
    csv_path.write_text("".join(lines[:-4]) + lines[-4][: len(lines[-4]) // 2], encoding="utf-8")
    resumed = harness.run_evaluation(options(out))
    assert resumed.skipped == 4 and resumed.ran == 4
    rows = read_csv(csv_path)
    keys = [(r["problem_id"], r["scenario"], r["method"]) for r in rows]
    assert len(keys) == len(set(keys)) == 8
    by_key = {results.row_key(r): results.comparable(r) for r in resumed.rows}
    assert by_key == {results.row_key(r): results.comparable(r) for r in reference.rows}

    # nothing left to do: a third run runs nothing
    again = harness.run_evaluation(options(out))
    assert again.ran == 0 and again.skipped == 8
    # a different master seed must not mix with these rows
    with pytest.raises(problems.EvaluationError, match="different run"):
        harness.run_evaluation(options(out, seed=6))
    fresh = harness.run_evaluation(options(out, seed=6, resume=False))
    assert fresh.ran == 8


def test_worker_processes_reproduce_the_in_process_rows(tmp_path: Path) -> None:
    one = harness.run_evaluation(options(tmp_path / "one", problems=1, methods=(Method.RANDOM,)))
    two = harness.run_evaluation(options(tmp_path / "two", problems=1, methods=(Method.RANDOM,), workers=2))
    assert not two.errors
    assert [results.comparable(r) for r in one.rows] == [results.comparable(r) for r in two.rows]


@pytest.mark.ros
def test_via_ros_matches_the_pure_python_runner(tmp_path: Path) -> None:
    pytest.importorskip("rclpy")
    opts = options(tmp_path / "ros", problems=1, scenarios=(Scenario.PARTIALLY_OBSERVED,))
    report = harness.run_evaluation(opts)
    specs = problems.sample_problems(opts.source, 1, opts.seed)
    # the greedy row is kept; the random row is corrupted, so the comparison must catch exactly that one
    rows = [r if r["method"] == Method.GREEDY_DOMAIN.value else dict(r, leaves_visited="nowhere0") for r in report.rows]
    mismatches = via_ros.verify_via_ros(specs, opts, rows, tmp_path / "ros_logs")
    assert len(mismatches) == 1, mismatches
    assert "random" in mismatches[0] and "nowhere0" in mismatches[0]


@pytest.mark.ros
@pytest.mark.dataset
def test_via_ros_matches_the_runner_with_fitted_hallucination_on_the_data_set(tmp_path: Path, dataset_dir: Path) -> None:
    """The planner node reads the shipped fitted link model (its completion tables): same episodes."""
    pytest.importorskip("rclpy")
    from prophec_msgs_py.search import HallucinationModel

    opts = options(tmp_path / "ros", problems=1, scenarios=(Scenario.PARTIALLY_OBSERVED,), methods=(Method.PROPHEC_DOMAIN,),
                   source=problems.HouseSource(dataset_dir), config=PlannerConfig(hallucination_model=HallucinationModel.FITTED))
    report = harness.run_evaluation(opts)
    specs = problems.sample_problems(opts.source, 1, opts.seed)
    assert via_ros.verify_via_ros(specs, opts, report.rows, tmp_path / "ros_logs") == []


#: Problems of the interrupted run: enough work that the signal, sent once the first rows are
#: written, lands before the run ends (if it does not, the test skips rather than guess).
INTERRUPTED_PROBLEMS = 30


def test_ctrl_c_stops_a_pooled_run_and_the_rerun_resumes(tmp_path: Path) -> None:
    # A real SIGINT to a two-worker run (the workers ignore it; the parent stops them): exit 130, then
    # the rerun skips the rows already written. A worker interrupted mid-task used to hang the exit.
    import os
    import signal
    import subprocess
    import sys
    import time

    out = tmp_path / "eval"
    args = [sys.executable, "-m", "prophec_sim.evaluation.cli", "--out", str(out),
            "--problems", str(INTERRUPTED_PROBLEMS),
            "--floor-problems", "0", "--methods", "random,greedy_domain", "--house-pool", "40", "--workers", "2",
            "--seed", "5", "--no-progress", "--bootstrap-resamples", "100"]
    # its own process group, signalled as a whole: what Ctrl-C in a terminal does
    proc = subprocess.Popen(args, stdout=subprocess.DEVNULL, stderr=subprocess.PIPE, start_new_session=True)
    try:
        deadline = time.monotonic() + 180.0  # a hang guard, not a speed target
        while time.monotonic() < deadline and proc.poll() is None:
            csv_path = out / results.EPISODES_CSV
            if csv_path.exists() and len(csv_path.read_text(encoding="utf-8").splitlines()) >= 2:
                break
            time.sleep(0.2)
        if proc.poll() is not None:
            pytest.skip("the run finished before it could be interrupted")
        os.killpg(proc.pid, signal.SIGINT)
        _, err = proc.communicate(timeout=120)
    finally:
        if proc.poll() is None:
            os.killpg(proc.pid, signal.SIGKILL)
            proc.wait()
    if proc.returncode == 0:
        pytest.skip("the run finished before the signal reached it")
    assert proc.returncode == 130, err.decode()
    assert b"run again to resume" in err
    written = len(read_csv(out / results.EPISODES_CSV))
    assert 1 <= written < INTERRUPTED_PROBLEMS * 2 * 2
    resumed = harness.run_evaluation(options(out, problems=INTERRUPTED_PROBLEMS,
                                             methods=(Method.RANDOM, Method.GREEDY_DOMAIN),
                                             bootstrap_resamples=100, workers=2))
    assert resumed.skipped == written and resumed.ran == INTERRUPTED_PROBLEMS * 2 * 2 - written and not resumed.errors

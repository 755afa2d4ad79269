"""The pure-Python episode runner: outcomes, determinism, distances and the episode picture."""

from __future__ import annotations

import json
import math

import pytest

from prophec_msgs_py.dataset import load_dataset_house
from prophec_msgs_py.scene_graph import NodeClass
from prophec_msgs_py.search import EpisodeState, Method, PlannerConfig, Scenario
from prophec_sim.episode.cli import default_start_room, main
from prophec_sim.episode.record import Problem
from prophec_sim.episode.runner import run_episode
from prophec_sim.world.generator import DEFAULT_HOUSE_SEED, generate_house

#: A data-set house holding a laptop (house_0000 has one on a desk, found by a sweep below).
DATASET_LAPTOP_HOUSE = 0
FAST_METHODS = (Method.RANDOM, Method.GREEDY_DOMAIN, Method.PROPHEC_DOMAIN)
LANGUAGE_METHODS = (
    Method.GREEDY_LANG_SM, Method.GREEDY_LANG_GLOVE, Method.GREEDY_LANG_MINILM,
    Method.PROPHEC_SM, Method.PROPHEC_GLOVE, Method.PROPHEC_MINILM,
)


@pytest.fixture(scope="module")
def default_house():
    return generate_house(DEFAULT_HOUSE_SEED)


def test_a_shared_path_memo_changes_no_result(default_house) -> None:
    from prophec_sim.world.navigation import PathMemo

    memo = PathMemo(default_house.grid)
    for scenario in Scenario:
        problem = Problem(default_start_room(default_house), "laptop", scenario)
        for method in FAST_METHODS:
            plain = run_episode(default_house, problem, method)
            shared = run_episode(default_house, problem, method, paths=memo)
            assert [(s.leaf, s.astar_m, s.found) for s in shared.steps] == [(s.leaf, s.astar_m, s.found) for s in plain.steps]
            assert (shared.oracle_astar_m, shared.outcome) == (plain.oracle_astar_m, plain.outcome)
    assert len(memo) > 0
    with pytest.raises(ValueError, match="another grid"):
        run_episode(generate_house(DEFAULT_HOUSE_SEED + 1), problem, Method.RANDOM, paths=memo)


def test_default_household_episode_finds_the_laptop(default_house) -> None:
    problem = Problem(default_start_room(default_house), "laptop", Scenario.PARTIALLY_OBSERVED)
    result = run_episode(default_house, problem, Method.PROPHEC_DOMAIN)
    assert result.outcome is EpisodeState.FOUND and result.found
    last = result.steps[-1]
    truth = default_house.graph
    assert any(truth.node(c).label == "laptop" for c in truth.children(last.leaf)), "found where a laptop is"
    assert not any(s.found for s in result.steps[:-1])
    assert len(set(result.leaves_visited)) == result.leaf_steps, "no leaf is checked twice"
    assert result.astar_distance_m >= result.oracle_astar_m - 1e-9
    assert result.graph_distance_m >= result.oracle_graph_m - 1e-9
    assert result.astar_distance_m == pytest.approx(sum(s.astar_m for s in result.steps))
    assert len(result.planning_times_s) == result.leaf_steps


@pytest.mark.parametrize("method", FAST_METHODS)
def test_same_seed_same_episode(default_house, method: Method) -> None:
    problem = Problem(default_start_room(default_house), "laptop")
    a = run_episode(default_house, problem, method, PlannerConfig(seed=3))
    b = run_episode(default_house, problem, method, PlannerConfig(seed=3))
    assert a.leaves_visited == b.leaves_visited
    assert [s.decision["first_actions"] for s in a.steps] == [s.decision["first_actions"] for s in b.steps]


def test_random_search_depends_on_the_seed(default_house) -> None:
    problem = Problem(default_start_room(default_house), "laptop")
    orders = {run_episode(default_house, problem, Method.RANDOM, PlannerConfig(seed=s)).leaves_visited for s in range(5)}
    assert len(orders) > 1


def test_absent_target_exhausts_the_house(default_house) -> None:
    problem = Problem(default_start_room(default_house), "unicorn", Scenario.FULLY_KNOWN)
    result = run_episode(default_house, problem, Method.GREEDY_DOMAIN)
    assert result.outcome is EpisodeState.EXHAUSTED
    furniture = {n.id for n in default_house.graph if n.node_class is NodeClass.FURNITURE}
    rooms = {n.id for n in default_house.graph if n.node_class is NodeClass.ROOM}
    # Every furniture piece is checked; a room is entered through its furniture or checked itself.
    assert furniture <= set(result.leaves_visited) <= furniture | (rooms - {problem.start_room})
    assert math.isinf(result.oracle_graph_m)


def test_step_limit_fails_the_episode(default_house) -> None:
    problem = Problem(default_start_room(default_house), "unicorn")
    result = run_episode(default_house, problem, Method.RANDOM, PlannerConfig(max_decisions=2))
    assert result.outcome is EpisodeState.FAILED and result.leaf_steps == 2
    assert "step limit" in result.reason


@pytest.mark.parametrize("scenario", list(Scenario))
@pytest.mark.parametrize("method", FAST_METHODS + LANGUAGE_METHODS)
def test_each_method_finds_the_laptop_in_a_dataset_house(dataset_dir, method: Method, scenario: Scenario) -> None:
    house = load_dataset_house(dataset_dir, DATASET_LAPTOP_HOUSE)
    assert "laptop" in house.object_types()
    result = run_episode(house, Problem(default_start_room(house), "laptop", scenario), method)
    assert result.found, result.reason


def test_cli_writes_result_json_and_picture(tmp_path) -> None:
    out_json, out_png = tmp_path / "result.json", tmp_path / "episode.png"
    code = main(["--method", "greedy_domain", "--out-json", str(out_json), "--out-png", str(out_png)])
    assert code == 0
    record = json.loads(out_json.read_text())
    assert record["outcome"] == "found" and record["target"] == "laptop"
    assert record["leaf_steps"] == len(record["steps"]) and record["steps"][0]["path"]
    assert out_png.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n" and out_png.stat().st_size > 10_000


def test_cli_rejects_bad_input(tmp_path, capsys) -> None:
    assert main(["--dataset-file", str(tmp_path / "missing.json")]) == 2
    assert "missing.json" in capsys.readouterr().err
    assert main(["--horizon", "0"]) == 2
    assert capsys.readouterr().err.strip() == "prophec_episode: horizon: 0 must be a whole number >= 1"


@pytest.mark.parametrize(("extra", "outcome", "code"), [
    (["--target", "laptop"], "found", 0),
    (["--target", "unicorn"], "exhausted", 1),
    (["--target", "unicorn", "--max-decisions", "1"], "failed", 1),
])
def test_cli_exit_code_says_whether_the_target_was_found(tmp_path, extra, outcome, code) -> None:
    """0 found, 1 the search ran and ended without finding it (exhausted, failed...), as prophec_search."""
    out = tmp_path / "r.json"
    assert main(["--method", "greedy_domain", *extra, "--out-json", str(out)]) == code
    assert json.loads(out.read_text())["outcome"] == outcome


def test_cli_help_states_the_exit_codes(capsys) -> None:
    from prophec_msgs_py.cli_errors import SEARCH_EXIT_CODES_EPILOG
    from prophec_sim.nodes.demo import main as demo_main
    from prophec_sim.nodes.search_client import build_parser

    for tool in (main, demo_main, lambda argv: build_parser().parse_args(argv)):
        with pytest.raises(SystemExit) as exit_info:
            tool(["--help"])
        assert exit_info.value.code == 0
        assert " ".join(SEARCH_EXIT_CODES_EPILOG.split()) in " ".join(capsys.readouterr().out.split())


def test_target_visible_at_the_start_is_found_without_a_step(dataset_dir) -> None:
    house = load_dataset_house(dataset_dir, DATASET_LAPTOP_HOUSE)
    # house_0000: a broom lies directly in utility_closet0, so it is seen on arrival.
    result = run_episode(house, Problem("utility_closet0", "broom"), Method.RANDOM)
    assert result.outcome is EpisodeState.FOUND and result.leaf_steps == 0
    assert "visible at the start" in result.reason


def test_every_decision_records_the_digest_of_the_maps_it_got(caplog: pytest.LogCaptureFixture) -> None:
    """The runner gives each decision the house's floor plans (``PlannerMaps.from_house``) and the
    record names their digest; a house without a grid gives map-less decisions (None), said once."""
    import dataclasses
    import logging

    from prophec_planner.planner_maps import PlannerMaps
    from prophec_sim.episode.record import Problem
    from prophec_sim.episode.runner import run_episode
    from prophec_sim.world.generator import generate_house

    house = generate_house(3)
    problem = Problem(house.rooms()[0], "laptop", Scenario.PARTIALLY_OBSERVED)
    result = run_episode(house, problem, Method.GREEDY_DOMAIN, PlannerConfig(seed=2))
    expected = PlannerMaps.from_house(house)
    assert expected is not None and result.steps
    assert {s.decision["map_digest"] for s in result.steps} == {expected.digest}
    gridless = dataclasses.replace(house, id="gridless-test-house", grid=None)
    with caplog.at_level(logging.INFO, logger="prophec_sim.episode.runner"):
        mapless = run_episode(gridless, problem, Method.GREEDY_DOMAIN, PlannerConfig(seed=2))
        run_episode(gridless, problem, Method.GREEDY_DOMAIN, PlannerConfig(seed=2))
    assert mapless.steps and {s.decision["map_digest"] for s in mapless.steps} == {None}
    said = [r.getMessage() for r in caplog.records if "gridless-test-house" in r.getMessage()]
    assert said == ["house gridless-test-house has no occupancy grid: the planners measure on the scene graph"]

"""Every console script given one bad input: exactly one line on stderr naming what was wrong, and
exit code 2 (the ROS nodes, whose bad input is a parameter, are in tests/test_node_bad_parameters.py)."""

from __future__ import annotations

import subprocess
import sys
from collections.abc import Callable, Sequence
from importlib import import_module
from pathlib import Path

import pytest
from prophec_msgs_py.cli_errors import EXIT_BAD_INPUT
from prophec_sim.hydra.cli import main as dsg_main

#: (script, module of its main, arguments, words the error line must hold). ``{tmp}`` is a fresh folder.
CASES: list[tuple[str, str, list[str], tuple[str, ...]]] = [
    ("house_info", "prophec_msgs_py.house_info", ["--file", "{tmp}/missing.json"], ("missing.json",)),
    ("prophec_fit_link_model", "prophec_msgs_py.statistics", ["--dataset", "{tmp}/nowhere"], ("nowhere",)),
    ("prophec_similarity", "prophec_planner.similarity_cli", ["--model", "nosuch", "cup"], ("nosuch",)),
    ("prophec_experience", "prophec_planner.experience.cli", ["info", "--store", "{tmp}/missing.sqlite"],
     ("missing.sqlite",)),
    ("prophec_episode", "prophec_sim.episode.cli", ["--start-room", "garage9"], ("garage9", "rooms:")),
    ("prophec_dsg", "prophec_sim.hydra.cli", ["info", "{tmp}/missing.json"], ("missing.json",)),
    ("prophec_demo", "prophec_sim.nodes.demo", ["--start-room", "attic9", "--out-dir", "{tmp}/demo"], ("attic9",)),
    ("navigation_benchmark", "prophec_sim.world.navigation_benchmark", ["--pairs", "many"], ("--pairs",)),
    ("generator_benchmark", "prophec_sim.world.generator_benchmark", ["--houses", "0"], ("--houses", ">= 1")),
    ("building_benchmark", "prophec_sim.episode.building_benchmark", ["--buildings", "0"], ("--buildings",)),
    ("node_benchmark", "prophec_sim.nodes.node_benchmark", ["--building", "castle"], ("castle",)),
    ("prophec_evaluate", "prophec_sim.evaluation.cli", ["--building-seed-base", "7"], ("--building-seed-base",)),
    ("prophec_context_choice", "prophec_sim.evaluation.context_choice",
     ["--dataset", "{tmp}", "--also", "nosuch"], ("nosuch",)),
    ("prophec_fit_experience", "prophec_sim.evaluation.experience_fit", ["--dataset", "{tmp}/nowhere"], ("nowhere",)),
    ("prophec_tune", "prophec_sim.evaluation.tune", ["--dataset", "{tmp}", "--methods", ","], ("method",)),
    ("prophec_learning_eval", "prophec_sim.evaluation.learning_cli", ["--study", "across", "--orders", "0"],
     ("--orders", ">= 1")),
    ("planner_benchmark", "prophec_sim.episode.planner_benchmark", ["--decisions", "0"], ("--decisions",)),
    ("geodesics_benchmark", "prophec_sim.episode.geodesics_benchmark", ["--min-cell-m", "0"], ("--min-cell-m",)),
    ("prophec_bag", "prophec_sim.bags.cli", ["info", "{tmp}/no_bag"], ("no_bag",)),
    ("prophec_search", "prophec_sim.nodes.search_client", ["--target", "cup", "--timeout-s", "0"], ("--timeout-s",)),
    ("prophec_kill_soak", "prophec_sim.hardening.kill_soak", ["--kill-points", "0"], ("--kill-points",)),
    ("prophec_fuzz", "prophec_sim.hardening.fuzz", ["--per-topic", "0"], ("--per-topic",)),
    ("prophec_long_run", "prophec_sim.hardening.long_run", ["--episodes", "none"], ("--episodes",)),
    ("prophec_two_hosts", "prophec_sim.hardening.two_hosts", ["--role", "guest"], ("guest",)),
    ("prophec_security", "prophec_msgs_py.security.cli", ["create-enclave", "{tmp}/ks", "/prophec/x"],
     ("not a keystore",)),
    ("security_benchmark", "prophec_msgs_py.security.benchmark", ["--iterations", "0"], ("--iterations",)),
    ("prophec_hallucination_check", "prophec_sim.evaluation.hallucination_check", ["--dataset", "{tmp}/nowhere"],
     ("nowhere",)),
]


def run_main(main: Callable[[Sequence[str]], int], argv: Sequence[str],
             capsys: pytest.CaptureFixture[str]) -> tuple[int, str]:
    """The exit code (returned, or argparse's ``SystemExit``) and what went to stderr."""
    try:
        code = main(list(argv))
    except SystemExit as exit_:
        code = exit_.code if isinstance(exit_.code, int) else EXIT_BAD_INPUT
    return code, capsys.readouterr().err


def assert_one_line(err: str, prog: str, words: Sequence[str]) -> None:
    lines = err.strip().splitlines()
    assert len(lines) == 1, err
    assert lines[0].startswith(prog), err
    for word in words:
        assert word in lines[0], (word, err)


def test_every_console_script_is_covered() -> None:
    """A script added to a setup.py without a case here fails this test (the ROS nodes are tested over
    DDS in tests/test_node_bad_parameters.py)."""
    nodes = {"planner", "household_sim", "executor", "dsg_bridge", "lossy_relay"}
    root = Path(__file__).resolve().parents[2]
    scripts: set[str] = set()
    for setup in root.glob("*/setup.py"):
        for line in setup.read_text(encoding="utf-8").splitlines():
            if " = " in line and ":main" in line:
                scripts.add(line.strip().strip('",').split(" = ")[0])
    assert scripts - nodes == {case[0] for case in CASES}


@pytest.mark.parametrize(("prog", "module", "argv", "words"), CASES, ids=[c[0] for c in CASES])
def test_bad_input_is_one_line_and_exit_2(prog: str, module: str, argv: list[str], words: tuple[str, ...],
                                          tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    main = import_module(module).main
    code, err = run_main(main, [a.replace("{tmp}", str(tmp_path)) for a in argv], capsys)
    assert code == EXIT_BAD_INPUT, err
    assert_one_line(err, prog, words)


#: (module of a main, arguments, words the error line must hold): the ``--secure`` options given badly.
SECURE_CASES: list[tuple[str, list[str], tuple[str, ...]]] = [
    ("prophec_sim.nodes.search_client", ["--target", "cup", "--keystore", "{tmp}/ks"], ("--keystore", "--secure")),
    ("prophec_sim.nodes.search_client", ["--target", "cup", "--secure", "--keystore", "{tmp}/nowhere"], ("nowhere",)),
    ("prophec_sim.nodes.demo", ["--keystore", "{tmp}/ks", "--out-dir", "{tmp}/demo"], ("--keystore needs --secure",)),
    ("prophec_sim.nodes.demo", ["--secure", "--keystore", "{tmp}", "--out-dir", "{tmp}/demo"], ("exists already",)),
    ("prophec_sim.bags.cli", ["verify", "{tmp}/no_bag", "--keystore", "{tmp}"], ("no_bag",)),
]


@pytest.mark.parametrize(("module", "argv", "words"), SECURE_CASES, ids=[" ".join(c[1][-2:]) for c in SECURE_CASES])
def test_bad_secure_options_are_one_line_and_exit_2(module: str, argv: list[str], words: tuple[str, ...],
                                                    tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    main = import_module(module).main
    code, err = run_main(main, [a.replace("{tmp}", str(tmp_path)) for a in argv], capsys)
    assert code == EXIT_BAD_INPUT, err
    assert len(err.strip().splitlines()) == 1, err
    for word in words:
        assert word in err, (word, err)


def test_episode_start_room_error_names_the_house_and_its_rooms(capsys: pytest.CaptureFixture[str]) -> None:
    from prophec_sim.episode.cli import main
    from prophec_sim.world.generator import DEFAULT_HOUSE_SEED, generate_house

    house = generate_house(DEFAULT_HOUSE_SEED)
    code, err = run_main(main, ["--start-room", "garage9"], capsys)
    assert code == EXIT_BAD_INPUT
    assert_one_line(err, "prophec_episode", (f"no room garage9 in house {house.id}; rooms: {', '.join(house.rooms())}",))


def test_episode_on_a_spark_dsg_file_with_a_room_it_lacks(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    from prophec_sim.episode.cli import main

    graph = tmp_path / "seed3.json"
    assert dsg_main(["export", "--house-seed", "3", str(graph)]) == 0
    capsys.readouterr()
    code, err = run_main(main, ["--dsg-file", str(graph), "--start-room", "attic7"], capsys)
    assert code == EXIT_BAD_INPUT
    assert_one_line(err, "prophec_episode", ("'attic7' is not a room of the graph", "rooms (Spark-DSG symbol):"))


def test_the_installed_script_prints_no_traceback(tmp_path: Path) -> None:
    """Through the interpreter, as a user runs it: one line, exit 2, no traceback."""
    result = subprocess.run([sys.executable, "-m", "prophec_sim.episode.cli", "--start-room", "garage9"],
                            capture_output=True, text=True, timeout=120, cwd=tmp_path)
    assert result.returncode == EXIT_BAD_INPUT, result.stderr
    assert "Traceback" not in result.stderr
    assert_one_line(result.stderr, "prophec_episode", ("garage9",))


# -- the file a tool was given is of the other kind ------------------------------------------------


def test_prophec_dsg_on_a_prophec_house_file_says_what_the_file_is(tmp_path: Path,
                                                                    capsys: pytest.CaptureFixture[str]) -> None:
    graph, house_file = tmp_path / "seed3.json", tmp_path / "house_seed3.json"
    assert dsg_main(["export", "--house-seed", "3", str(graph)]) == 0
    assert dsg_main(["import", str(graph), "--out", str(house_file)]) == 0
    capsys.readouterr()
    for command in (["info", str(house_file)], ["import", str(house_file), "--out", str(tmp_path / "x.json")]):
        code, err = run_main(dsg_main, command, capsys)
        assert code == EXIT_BAD_INPUT
        assert_one_line(err, "prophec_dsg", ("house_seed3.json is a prophec household file (data set format), "
                                             "not a Spark-DSG graph", "--dataset-file", "house_info"))
        assert "SPARK-DSG" not in err and "layer_ids" not in err


@pytest.mark.dataset
def test_prophec_dsg_info_on_a_dataset_house(dataset_dir: Path, capfd: pytest.CaptureFixture[str]) -> None:
    """The data-set file itself: no Spark-DSG warning (printed by its C++ core, so captured at fd level)."""
    code = dsg_main(["info", str(dataset_dir / "house_0007.json")])
    err = capfd.readouterr().err
    assert code == EXIT_BAD_INPUT
    assert err.strip() == (f"prophec_dsg info: house_0007.json is a prophec household file (data set format), not a "
                           f"Spark-DSG graph: use prophec_episode --dataset-file {dataset_dir / 'house_0007.json'}, "
                           f"or house_info --file {dataset_dir / 'house_0007.json'}")


def test_a_spark_dsg_graph_given_as_a_dataset_file(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    from prophec_sim.episode.cli import main

    graph = tmp_path / "seed3.json"
    assert dsg_main(["export", "--house-seed", "3", str(graph)]) == 0
    capsys.readouterr()
    code, err = run_main(main, ["--dataset-file", str(graph)], capsys)
    assert code == EXIT_BAD_INPUT
    assert_one_line(err, "prophec_episode", ("seed3.json is a Spark-DSG graph, not a prophec household file",
                                             "--dsg-file"))


def test_a_json_file_of_neither_kind(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    other, text = tmp_path / "list.json", tmp_path / "notes.json"
    other.write_text("[1, 2, 3]", encoding="utf-8")
    text.write_text("rooms: kitchen", encoding="utf-8")
    code, err = run_main(dsg_main, ["info", str(other)], capsys)
    assert code == EXIT_BAD_INPUT
    assert_one_line(err, "prophec_dsg info", ("list.json is JSON but not a Spark-DSG graph",))
    code, err = run_main(dsg_main, ["info", str(text)], capsys)
    assert code == EXIT_BAD_INPUT
    assert_one_line(err, "prophec_dsg info", ("notes.json is not JSON",))

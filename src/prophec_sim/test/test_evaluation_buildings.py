"""The evaluation's buildings set: problem draw and seeds, per-building link model, a small run's CSV
and summary (per size, step-capped episodes counted, pairing), determinism and resumption."""

from __future__ import annotations

import csv
import json
import math
from dataclasses import replace
from pathlib import Path

import numpy as np
import pytest

from prophec_msgs_py.building_tables import home_link_model, office_link_model
from prophec_msgs_py.household_tables import default_link_model
from prophec_msgs_py.scene_graph import NodeClass
from prophec_msgs_py.search import Method, PlannerConfig
from prophec_sim.evaluation import building_set, cli, harness, problems, results

SMALL = (("home", 1), ("office36", 1))
METHODS = (Method.RANDOM, Method.GREEDY_DOMAIN, Method.PROPHEC_DOMAIN)
#: small enough that random search on a 36-room office hits it (the run checks that some episode does)
STEP_CAP = 8


def small_options(out: Path, **changes: object) -> harness.EvaluationOptions:
    base = harness.EvaluationOptions(
        out_dir=out, methods=METHODS, source=problems.HouseSource(buildings=SMALL), seed=3, workers=1,
        bootstrap_resamples=200, progress=False, config=replace(PlannerConfig(), max_decisions=STEP_CAP),
    )
    return replace(base, **changes)


def read_csv(path: Path) -> list[dict[str, str]]:
    with path.open(newline="", encoding="utf-8") as handle:
        return list(csv.DictReader(handle))


# -- problems ------------------------------------------------------------------------------------------


def test_building_problems_use_reserved_seeds_ground_floor_starts_and_own_streams() -> None:
    source = problems.HouseSource(buildings=(("home", 3), ("office36", 2)))
    drawn = building_set.sample_building_problems(source, seed=0)
    assert [p.problem_id for p in drawn] == ["home-0000", "home-0001", "home-0002", "office36-0000", "office36-0001"]
    assert drawn == building_set.sample_building_problems(source, seed=0)
    assert building_set.sample_building_problems(source, seed=1) != drawn
    # problem i of a preset depends on (seed, preset, i) only: fewer homes, the offices first, same problems
    fewer = building_set.sample_building_problems(problems.HouseSource(buildings=(("office36", 2), ("home", 2))), 0)
    assert sorted(fewer, key=lambda p: p.problem_id) == sorted(drawn[:2] + drawn[3:], key=lambda p: p.problem_id)
    for spec in drawn:
        preset, seed = problems.parse_building_ref(spec.house_ref)
        assert building_set.preset_of(spec.house_ref) == preset
        assert seed == building_set.BUILDING_TEST_SEED_BASE + spec.index >= 200  # office tables: seeds 0..199
        house = source.load(spec.house_ref)
        graph = house.graph
        assert house.id == spec.house_id and len(house.floors()) >= 2
        assert graph.node(spec.start_room).node_class is NodeClass.ROOM
        assert graph.floor_of(spec.start_room) == house.floors()[0]
        assert spec.target in problems.placed_types(house, problems.TargetPlacement.FURNITURE)
        assert spec.target not in {graph.node(c).label for c in graph.children(spec.start_room)}
    assert len({p.seed for p in drawn}) == len(drawn)


def test_each_building_gets_its_own_link_model() -> None:
    source = problems.HouseSource(buildings=SMALL)
    office = source.load(problems.building_ref("office36", building_set.BUILDING_TEST_SEED_BASE))
    home = source.load(problems.building_ref("home", building_set.BUILDING_TEST_SEED_BASE))
    assert source.link_model_of(office).source == office_link_model().source
    assert source.link_model_of(home).source == home_link_model().source
    assert len({office_link_model().source, home_link_model().source, default_link_model().source}) == 3


def test_bad_buildings_input_is_named(tmp_path: Path) -> None:
    with pytest.raises(problems.EvaluationError, match="office999"):
        building_set.parse_buildings("office999=3")
    with pytest.raises(problems.EvaluationError, match="<preset>=<problems>"):
        building_set.parse_buildings("home")
    with pytest.raises(problems.EvaluationError, match="whole number"):
        building_set.parse_buildings("home=-1")
    with pytest.raises(problems.EvaluationError, match="twice"):
        building_set.parse_buildings("home=2,home=3")
    with pytest.raises(problems.EvaluationError, match="dataset"):
        problems.HouseSource(dataset_dir=tmp_path, buildings=SMALL)
    with pytest.raises(problems.EvaluationError, match="not a building"):
        building_set.preset_of("generator:3")
    with pytest.raises(SystemExit) as stop:
        cli.main(["--set", "buildings", "--dataset", str(tmp_path), "--out", str(tmp_path / "x")])
    assert stop.value.code == 2
    with pytest.raises(SystemExit) as stop:  # refused before any episode runs
        cli.main(["--set", "buildings", "--via-ros", "1", "--out", str(tmp_path / "y")])
    assert stop.value.code == 2 and not (tmp_path / "y").exists()
    with pytest.raises(problems.EvaluationError, match="not the buildings set"):
        building_set.sample_building_problems(problems.HouseSource(pool=3), seed=0)


# -- a small run -----------------------------------------------------------------------------------------


def _capped_in_csv(rows: list[dict[str, str]]) -> set[tuple[str, str, str]]:
    """The step-capped episodes read straight from the CSV (the slow twin of the summary's count)."""
    return {(r["problem_id"], r["scenario"], r["method"]) for r in rows
            if r["found"] == "0" and r["outcome"] == "failed" and int(r["decisions"]) == STEP_CAP}


def test_small_buildings_run_writes_per_size_summary_counts_capped_and_pairs(tmp_path: Path) -> None:
    out = tmp_path / "run"
    report = harness.run_evaluation(small_options(out))
    assert not report.errors
    rows = read_csv(out / results.EPISODES_CSV)
    assert len(rows) == 2 * 2 * len(METHODS) and tuple(rows[0]) == results.CSV_FIELDS
    assert [r["problem_id"] for r in read_csv(out / results.PROBLEMS_CSV)] == ["home-0000", "office36-0000"]
    capped = _capped_in_csv(rows)
    assert capped, "the step cap is meant to stop some episode of this run"
    assert all(int(r["leaf_steps"]) <= STEP_CAP for r in rows)

    data = json.loads((out / "summary.json").read_text(encoding="utf-8"))
    assert [g["group"] for g in data["groups"]] == ["home", "office36"]
    for group in data["groups"]:
        in_group = [r for r in rows if building_set.preset_of(r["house_ref"]) == group["group"]]
        assert len(group["cells"]) == 2 * len(METHODS)
        for cell in group["cells"]:
            cell_rows = [r for r in in_group if r["scenario"] == cell["scenario"] and r["method"] == cell["method"]]
            keys = {(r["problem_id"], r["scenario"], r["method"]) for r in cell_rows}
            assert cell["episodes"] == len(cell_rows) == 1
            assert cell["capped"] == len(keys & capped)
            assert cell["success"]["mean"] == pytest.approx(np.mean([r["found"] == "1" for r in cell_rows]))
            assert cell["metres_all"]["n"] == len(cell_rows)  # capped episodes are not dropped
        for diff in group["paired_differences"]:
            a = {r["problem_id"]: float(r["astar_m"]) for r in in_group
                 if r["scenario"] == diff["scenario"] and r["method"] == diff["method"] and r["found"] == "1"}
            b = {r["problem_id"]: float(r["astar_m"]) for r in in_group
                 if r["scenario"] == diff["scenario"] and r["method"] == diff["reference"] and r["found"] == "1"}
            both = sorted(set(a) & set(b))
            assert diff["difference_m"]["n"] == len(both)
            if both:
                assert diff["difference_m"]["mean"] == pytest.approx(np.mean([a[p] - b[p] for p in both]))
    pairs = {(d["method"], d["reference"]) for d in data["groups"][0]["paired_differences"]}
    assert ("prophec_domain", "greedy_domain") in pairs and ("prophec_domain", "random") in pairs

    text = (out / "summary.md").read_text(encoding="utf-8")
    for heading in ("## home, fully_known", "## home, partially_observed", "## office36, fully_known",
                    "## office36, partially_observed", "paired differences"):
        assert heading in text
    assert f"Step cap: {STEP_CAP} decisions" in text
    for spec in ("home-0000", "office36-0000"):
        for scenario in ("fully_known", "partially_observed"):
            count = sum(1 for k in capped if k[:2] == (spec, scenario))
            section = text.split(f"## {spec.split('-')[0]}, {scenario}:")[1]
            assert section.split("\n")[2].startswith(f"{count} of {len(METHODS)} episodes capped")
    assert (out / "office36" / "steps_vs_distance_partially_observed.png").exists() or all(
        r["found"] == "0" for r in rows if r["house_ref"].startswith("building:office36") and r["scenario"] == "partially_observed"
    )

    # determinism: a fresh pooled run elsewhere gives the same rows (timings aside); a rerun here resumes all
    again = harness.run_evaluation(small_options(tmp_path / "again", workers=2))  # pooled: completion order varies
    assert [results.comparable(r) for r in again.rows] == [results.comparable(r) for r in report.rows]
    untimed = [name for name in results.CSV_FIELDS if name not in results.TIMING_FIELDS]
    assert [[r[n] for n in untimed] for r in read_csv(tmp_path / "again" / results.EPISODES_CSV)] == [
        [r[n] for n in untimed] for r in rows]  # the same file, row for row
    assert [(r["problem_id"], r["scenario"], r["method"]) for r in rows] == [
        (p, s, m.value) for p in ("home-0000", "office36-0000") for s in ("fully_known", "partially_observed")
        for m in METHODS]  # task order, whatever the completion order
    resumed = harness.run_evaluation(small_options(out))
    assert (resumed.ran, resumed.skipped) == (0, len(rows))
    assert [results.comparable(r) for r in resumed.rows] == [results.comparable(r) for r in report.rows]
    assert not any(math.isnan(float(r["astar_m"])) for r in rows)


def test_cli_runs_the_buildings_set(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    out = tmp_path / "cli"
    status = cli.main(["--set", "buildings", "--buildings", "home=1", "--methods", "random,greedy_domain",
                       "--scenarios", "fully_known", "--out", str(out), "--workers", "1", "--no-progress",
                       "--bootstrap-resamples", "50", "--seed", "2"])
    assert status == 0
    assert "## home, fully_known: 1 problems" in capsys.readouterr().out
    assert [r["house_ref"] for r in read_csv(out / results.PROBLEMS_CSV)] == [
        problems.building_ref("home", building_set.BUILDING_TEST_SEED_BASE)]


def test_building_seed_base_moves_the_set_to_the_tuning_seeds(tmp_path: Path) -> None:
    """``building_seed_base`` only moves the generator seeds (problem draws keep their own streams);
    the labels say TUNING seeds, the manifest records the base; bad bases and planner settings are named."""
    tuning = problems.HouseSource(buildings=(("home", 2),), building_seed_base=0)
    drawn = building_set.sample_building_problems(tuning, seed=0)
    assert [problems.parse_building_ref(p.house_ref) for p in drawn] == [("home", 0), ("home", 1)]
    test_set = building_set.sample_building_problems(problems.HouseSource(buildings=(("home", 2),)), seed=0)
    assert [problems.parse_building_ref(p.house_ref)[1] for p in test_set] == [1000, 1001]
    assert "TUNING" in tuning.split_label and "TUNING" not in problems.HouseSource(buildings=SMALL).split_label
    assert tuning.describe()["seed_base"] == 0
    with pytest.raises(problems.EvaluationError, match="building seed base"):
        problems.HouseSource(buildings=SMALL, building_seed_base=-1)
    with pytest.raises(SystemExit) as stop:  # houses take no building seed base
        cli.main(["--building-seed-base", "0", "--out", str(tmp_path / "h")])
    assert stop.value.code == 2
    with pytest.raises(SystemExit) as stop:
        cli.main(["--set", "buildings", "--unseen-floor-rooms", "0", "--out", str(tmp_path / "u")])
    assert stop.value.code == 2 and not (tmp_path / "u").exists()


def test_cli_passes_the_floor_setting_and_seed_base(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    out = tmp_path / "tuning"
    status = cli.main(["--set", "buildings", "--buildings", "home=1", "--methods", "greedy_domain",
                       "--scenarios", "partially_observed", "--out", str(out), "--workers", "1", "--no-progress",
                       "--bootstrap-resamples", "50", "--building-seed-base", "0", "--floor-hallucination", "off",
                       "--unseen-floor-rooms", "3"])
    assert status == 0
    capsys.readouterr()
    assert [r["house_ref"] for r in read_csv(out / results.PROBLEMS_CSV)] == [problems.building_ref("home", 0)]
    manifest = json.loads((out / "run.json").read_text(encoding="utf-8"))
    assert manifest["planner"]["floor_hallucination"] == "off" and manifest["planner"]["unseen_floor_rooms"] == 3
    assert manifest["source"]["seed_base"] == 0

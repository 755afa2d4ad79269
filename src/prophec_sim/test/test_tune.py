"""prophec_tune and the tuned-parameters file: the sweep's bookkeeping, the choice, what is written."""

from __future__ import annotations

import json
from pathlib import Path

import pytest

from prophec_msgs_py.search import PlannerConfig
from prophec_msgs_py.tuned import TunedParametersError, parse_tuned, tuned_parameters
from prophec_planner.hallucination import FURNITURE_RADIUS_M, ROOM_OFFSET_M, HallucinationGeometry
from prophec_sim.evaluation import tune

CURRENT = {"eta_per_m": 0.02, "similarity_scale": 10.0, "temperature": 1.0, "furniture_radius_m": 4.5, "room_offset_m": 6.5}


def values(**changes: float) -> tune.Values:
    return tuple((k, float(changes.get(k, v))) for k, v in CURRENT.items())


def test_defaults_are_read_from_the_shipped_file() -> None:
    tuned = tuned_parameters()
    config = PlannerConfig()
    assert {k: getattr(config, k) for k in tuned.planner} == dict(tuned.planner)
    assert (FURNITURE_RADIUS_M, ROOM_OFFSET_M) == (tuned.hallucination["furniture_radius_m"], tuned.hallucination["room_offset_m"])
    assert HallucinationGeometry().furniture_radius_m == FURNITURE_RADIUS_M
    assert "reference code" in tuned.not_tuned["trajectories"] and "reference code" in tuned.not_tuned["hallucinations"]
    assert "paper" in tuned.not_tuned["horizon"]


def test_malformed_tuned_files_are_named() -> None:
    good = tuned_parameters().to_dict()
    assert parse_tuned(good) == tuned_parameters()
    with pytest.raises(TunedParametersError, match="format"):
        parse_tuned({**good, "format": "other/1"})
    with pytest.raises(TunedParametersError, match="planner"):
        parse_tuned({**good, "planner": {"eta_per_m": 0.02}})
    with pytest.raises(TunedParametersError, match=r"hallucination\.room_offset_m"):
        parse_tuned({**good, "hallucination": {"furniture_radius_m": 4.5, "room_offset_m": -1.0}})


def test_buildings_section_is_optional_and_checked() -> None:
    """The building-scale choice (``buildings``) is optional (older files load) and validated by name."""
    good = tuned_parameters().to_dict()
    without = {k: v for k, v in good.items() if k != "buildings"}
    assert parse_tuned(without).buildings is None and "buildings" not in parse_tuned(without).to_dict()
    section = {"floor_hallucination": "off", "unseen_floor_rooms": None, "provenance": {"seeds": "0..29"}}
    assert parse_tuned({**without, "buildings": section}).to_dict()["buildings"] == section
    with pytest.raises(TunedParametersError, match="buildings: need exactly"):
        parse_tuned({**without, "buildings": {"floor_hallucination": "off"}})
    with pytest.raises(TunedParametersError, match=r"buildings\.unseen_floor_rooms"):
        parse_tuned({**without, "buildings": {**section, "unseen_floor_rooms": 0}})
    with pytest.raises(TunedParametersError, match=r"buildings\.floor_hallucination"):
        parse_tuned({**without, "buildings": {**section, "floor_hallucination": 3}})


def test_stage_configurations_hold_the_current_value_first() -> None:
    configs = tune.stage_configurations(CURRENT, "eta_per_m", (0.0, 0.02, 0.05))
    # the current 0.02 once (it is also a grid value), first
    assert configs == [values(), values(eta_per_m=0.0), values(eta_per_m=0.05)]
    with pytest.raises(tune.EvaluationError, match="not a tuned parameter"):
        tune.stage_configurations(CURRENT, "horizon", (3.0,))


def synthetic_score(configs: list[tune.Values]) -> dict[tune.Values, tune.Score]:
    """Metres known in closed form: best at eta 0.05 and at scale / temperature = 20 (they interact);
    temperature 2 also loses some episodes."""
    out = {}
    for config in configs:
        v = dict(config)
        metres = 10.0 + 100.0 * (v["eta_per_m"] - 0.05) ** 2 + (v["similarity_scale"] / v["temperature"] - 20.0) ** 2
        out[config] = tune.Score(config, metres, {}, 0.5 if v["temperature"] == 2.0 else 1.0, 4)
    return out


def test_coordinate_descent_follows_the_interaction_a_one_at_a_time_sweep_misses() -> None:
    grids = {"eta_per_m": (0.0, 0.05), "similarity_scale": (10.0, 20.0), "temperature": (0.5, 1.0, 2.0)}
    best, stages = tune.descend(CURRENT, grids, synthetic_score)
    # eta -> 0.05; scale at temperature 1 -> 20; temperature at scale 20 -> 1 (20 / 1 = 20). Swept apart,
    # scale 20 and temperature 0.5 would each look best from (10, 1), and together give 40: worse.
    assert best == {**CURRENT, "eta_per_m": 0.05, "similarity_scale": 20.0, "temperature": 1.0}
    assert [name for name, _ in stages] == list(grids)
    assert [len(scores) for _, scores in stages] == [3, 2, 3]  # current value + grid, repeats once
    calls: list[int] = []

    def counting(configs: list[tune.Values]) -> dict[tune.Values, tune.Score]:
        calls.append(len(configs))
        return synthetic_score(configs)

    tune.descend(CURRENT, grids, counting)
    assert sum(calls) == 3 + 1 + 2  # configurations already scored in an earlier stage are not rerun
    table = tune.sweep_table(stages, best, [])
    assert "| 2 | similarity_scale | 20 |" in table and table.count("kept") == 3


def test_tiny_sweep_reads_only_the_tuning_split_and_writes_a_loadable_file(dataset_dir: Path, tmp_path: Path,
                                                                          capsys: pytest.CaptureFixture[str]) -> None:
    out = tmp_path / "tuned.json"
    status = tune.main([
        "--dataset", str(dataset_dir), "--problems", "1", "--methods", "prophec_domain", "--workers", "1",
        "--eta-per-m", "0.02,0.05", "--similarity-scale", "", "--temperature", "", "--furniture-radius-m", "",
        "--room-offset-m", "", "--out", str(out), "--no-progress",
    ])
    assert status == 0
    printed = capsys.readouterr().out
    assert "tuning (houses 0..499), 1 problems" in printed and "| eta_per_m | 0.05 |" in printed
    data = json.loads(out.read_text())
    written = parse_tuned(data)
    assert written.provenance["houses"] == "data set, tuning (houses 0..499) only"
    assert written.planner["eta_per_m"] in (0.02, 0.05) and written.hallucination == tuned_parameters().hallucination
    assert len(written.provenance["sweep"]) == 2
    assert written.not_tuned == tuned_parameters().not_tuned

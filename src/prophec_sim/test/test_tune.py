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


def test_one_at_a_time_configurations_start_from_the_current_values() -> None:
    grids = {"eta_per_m": (0.0, 0.02, 0.05), "room_offset_m": (5.0, 8.0)}
    configs = tune.sweep_configurations(CURRENT, grids)
    # the current values once (0.02 is both the current eta and a grid value), then 2 + 2 variations
    assert configs == [values(), values(eta_per_m=0.0), values(eta_per_m=0.05), values(room_offset_m=5.0), values(room_offset_m=8.0)]
    with pytest.raises(tune.EvaluationError, match="not a tuned parameter"):
        tune.sweep_configurations(CURRENT, {"horizon": (3.0,)})


def test_choice_prefers_success_then_fewer_metres() -> None:
    grids = {"eta_per_m": (0.0, 0.02, 0.05), "temperature": (0.5, 1.0)}
    metres = {values(): 20.0, values(eta_per_m=0.0): 25.0, values(eta_per_m=0.05): 12.0,
              values(temperature=0.5): 10.0}
    success = {values(temperature=0.5): 0.9}  # fewest metres but fails some episodes: not chosen
    scores = {v: tune.Score(v, m, {}, success.get(v, 1.0), 4) for v, m in metres.items()}
    assert tune.choose(CURRENT, grids, scores) == {**CURRENT, "eta_per_m": 0.05}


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

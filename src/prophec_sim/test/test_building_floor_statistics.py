"""Floor statistics of generated buildings (the tables' ``floors`` section) and the upper-floor
comparison's pieces (``building_benchmark``)."""

from __future__ import annotations

import json
from importlib import resources

import pytest
from prophec_msgs_py.building_tables import office_link_model
from prophec_msgs_py.scene_graph import NodeClass
from prophec_msgs_py.search import PlannerConfig, Scenario

from prophec_sim.episode.building_benchmark import upper_floor_effect, upper_floor_problems, without_floors
from prophec_sim.world.building_generator import (
    FLOOR_LABELS,
    GeneratorError,
    generate_preset,
    measure_floor_statistics,
)

#: Seeds re-measured here (the stored section covers 0..199).
SEEDS = range(3)


@pytest.mark.parametrize("kind", ["office", "home"])
def test_floor_statistics_count_the_rooms_of_each_floor(kind: str) -> None:
    stats = measure_floor_statistics(SEEDS, kind)
    presets = stats["presets"]
    assert stats["buildings"] == len(presets) * len(SEEDS)
    expected_floors: dict[str, int] = {}
    expected_rooms: dict[str, dict[str, int]] = {}
    for preset in presets:
        for seed in SEEDS:
            graph = generate_preset(preset, seed).graph
            floors = graph.of_class(NodeClass.FLOOR)
            expected_floors[str(len(floors))] = expected_floors.get(str(len(floors)), 0) + 1
            for floor in floors:
                rooms = sum(1 for r in graph.of_class(NodeClass.ROOM) if graph.floor_of(r.id) == floor.id)
                row = expected_rooms.setdefault(floor.label, {})
                row[str(rooms)] = row.get(str(rooms), 0) + 1
    assert stats["floor_counts"] == expected_floors
    assert stats["floor_room_counts"] == expected_rooms
    assert list(stats["floor_room_counts"]) == [label for label in FLOOR_LABELS if label in expected_rooms]


def test_stored_floor_section_holds_what_the_generator_makes() -> None:
    """Every floor of a few re-generated buildings has a count the stored section counted."""
    data = json.loads(resources.files("prophec_msgs_py").joinpath("building_tables.json").read_text(encoding="utf-8"))
    for kind in ("office", "home"):
        stored = data["floors"][kind]
        fresh = measure_floor_statistics(SEEDS, kind)
        assert stored["presets"] == fresh["presets"]
        for count in fresh["floor_counts"]:
            assert stored["floor_counts"].get(count, 0) > 0
        for label, row in fresh["floor_room_counts"].items():
            for rooms in row:
                assert stored["floor_room_counts"][label].get(rooms, 0) > 0, (kind, label, rooms)


def test_unknown_kind_is_refused() -> None:
    with pytest.raises(GeneratorError, match="kind"):
        measure_floor_statistics(SEEDS, "castle")


def test_upper_floor_problems_have_no_target_on_the_ground_floor() -> None:
    problems = upper_floor_problems(list(SEEDS))
    assert problems
    for seed, problem in problems:
        graph = generate_preset("office36", seed).graph
        holders = [n for n in graph.of_class(NodeClass.OBJECT) if n.label == problem.target]
        assert holders and all(graph.floor_of(n.id) != "floor0" for n in holders)
        assert graph.floor_of(problem.start_room) == "floor0"
        assert problem.scenario is Scenario.PARTIALLY_OBSERVED


def test_without_floors_is_the_floorless_model() -> None:
    model = without_floors(office_link_model())
    assert not model.has_floors and model.room_type == office_link_model().room_type


def test_upper_floor_effect_prints_paired_lines() -> None:
    lines = upper_floor_effect([0], PlannerConfig(max_decisions=3))
    assert lines[0].startswith("upper-floor problems: 1 of 1")
    assert [line.split(":")[0] for line in lines[1:]] == [
        "upper-floor prophec_domain before -> after",
        "upper-floor prophec_plus_domain before -> tables_only",
        "upper-floor prophec_plus_domain before -> after",
    ]

"""Occupancy-grid frame conversions, planner-config validation and link-model checks."""

from __future__ import annotations

import numpy as np
import pytest
from prophec_msgs_py.link_model import LinkModel, LinkModelError
from prophec_msgs_py.occupancy_grid import GridError, OccupancyGrid
from prophec_msgs_py.search import ConfigError, PlannerConfig


def test_image_rows_flip_into_the_map_frame() -> None:
    image = np.zeros((4, 5), dtype=bool)
    image[0, 4] = True  # top-right pixel of the picture
    grid = OccupancyGrid.from_image(image, resolution_m=0.5, origin=(-0.25, -0.25))
    assert grid.occupied[3, 4], "the image's top row is the map's highest y"
    assert grid.centre_of((3, 4)) == pytest.approx((2.0, 1.5))
    assert grid.cell_of((2.0, 1.5)) == (3, 4)
    assert not grid.is_free((3, 4)) and grid.is_free((0, 0)) and not grid.is_free((9, 9))
    assert np.array_equal(grid.to_image(), image)
    with pytest.raises(GridError, match="outside"):
        grid.cell_of((100.0, 0.0))
    with pytest.raises(GridError, match="2-D bool"):
        OccupancyGrid(np.zeros((2, 2), dtype=np.uint8), 0.1)


def test_planner_config_names_the_bad_parameter() -> None:
    assert PlannerConfig().horizon == 3
    for bad, name in [({"horizon": 0}, "horizon"), ({"temperature": 0.0}, "temperature"),
                      ({"eta_per_m": float("nan")}, "eta_per_m"), ({"seed": -1}, "seed"),
                      ({"trajectories": True}, "trajectories"),
                      ({"hallucinations": 10**7}, "hallucinations: 10000000 is above the maximum 1000"),
                      ({"max_decisions": 10**6}, "max_decisions")]:
        with pytest.raises(ConfigError, match=name):
            PlannerConfig(**bad)


def _tiny_model(**overrides) -> dict:
    data = {
        "format": "prophec-link-model/1",
        "room_count": {"2": 1.0},
        "room_type": {"kitchen": 0.5, "bathroom": 0.5},
        "room_adjacency": {"kitchen": {"bathroom": 1.0}, "bathroom": {"kitchen": 1.0}},
        "furniture_count": {"kitchen": {"1": 1.0}, "bathroom": {"1": 1.0}},
        "furniture_given_room": {"kitchen": {"fridge": 1.0}, "bathroom": {"toilet": 1.0}},
        "object_given_furniture": {"fridge": {"milk": 1.0}, "toilet": {"toilet_paper": 1.0}},
        "object_given_room": {"kitchen": {"milk": 1.0}, "bathroom": {"toilet_paper": 1.0}},
        "direct_in_room": {"milk": 0.0, "toilet_paper": 0.0},
    }
    data.update(overrides)
    return data


def test_link_model_round_trip_and_errors(tmp_path) -> None:
    model = LinkModel.from_dict(_tiny_model())
    path = tmp_path / "model.json"
    model.save(path)
    assert LinkModel.load(path) == model
    assert model.max_rooms() == 2 and model.object_types == ("milk", "toilet_paper")
    with pytest.raises(LinkModelError, match=r"furniture_given_room\['kitchen'\]: probabilities sum to 0.5"):
        LinkModel.from_dict(_tiny_model(furniture_given_room={"kitchen": {"fridge": 0.5}}))
    with pytest.raises(LinkModelError, match="missing table 'room_type'"):
        LinkModel.from_dict({k: v for k, v in _tiny_model().items() if k != "room_type"})
    with pytest.raises(LinkModelError, match="not JSON"):
        (tmp_path / "bad.json").write_text("{")
        LinkModel.load(tmp_path / "bad.json")

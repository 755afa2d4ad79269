"""The planner counts an observation only when the scene graph shows what the check found
(``prophec_planner.nodes.admission.target_in``); the sim's world decides what a check finds
(``world.household.World.check``). The two rules must agree on every check, or the planner rejects
genuine observations (a target lying loose in a room, found by checking furniture there)."""

from __future__ import annotations

import numpy as np
import pytest

from prophec_msgs_py.dataset import load_dataset_house
from prophec_msgs_py.house import House
from prophec_msgs_py.search import Scenario
from prophec_planner.nodes.admission import target_in
from prophec_sim.world.generator import generate_house
from prophec_sim.world.household import World

#: Generated houses and (start room, target) draws per house the rule is compared on.
GENERATED_SEEDS = range(12)
DRAWS_PER_HOUSE = 4
#: Data-set houses (tuning split) compared too.
DATASET_HOUSES = (0, 4, 7, 42, 123)


def _compare(house: House, rng: np.random.Generator) -> int:
    """Check leaves in random order until the target is found; return how many checks agreed."""
    agreed = 0
    rooms, targets = house.rooms(), house.object_types()
    for scenario in Scenario:
        for _ in range(DRAWS_PER_HOUSE):
            start = rooms[int(rng.integers(len(rooms)))]
            target = targets[int(rng.integers(len(targets)))]
            world = World(house, scenario, start, target)
            while not world.found:
                leaves = [n.id for n in world.observed if n.is_container and not n.explored]
                if not leaves:
                    break
                leaf = leaves[int(rng.integers(len(leaves)))]
                reveal = world.check(leaf)
                assert target_in(world.observed, leaf, target) == reveal.found, (house.id, scenario, start, target, leaf)
                agreed += 1
    return agreed


def test_the_planner_explains_a_check_exactly_when_the_world_reports_it_on_generated_houses() -> None:
    rng = np.random.default_rng(0)
    checks = sum(_compare(generate_house(seed), rng) for seed in GENERATED_SEEDS)
    assert checks > 100  # the comparison ran


@pytest.mark.dataset
def test_the_planner_explains_a_check_exactly_when_the_world_reports_it_on_dataset_houses(dataset_dir) -> None:
    rng = np.random.default_rng(1)
    checks = sum(_compare(load_dataset_house(dataset_dir, number), rng) for number in DATASET_HOUSES)
    assert checks > 50

"""The episode the attack tests (``test_unsigned_defences``, ``test_map_identity``) run and the
forged floor plan they publish: one suite on house 4 searching for the milk, which the episode runner
finds at fridge0 after 3 decisions on the true floor plan and the forged wall would make unreachable,
so an attack that got through changes an outcome the tests compare with the runner's."""

from __future__ import annotations

import numpy as np

from ros_harness import EXECUTOR, PLANNER, SIM, Probe, ProcessGroup

from prophec_msgs_py import messages, topics
from prophec_msgs_py.occupancy_grid import OccupancyGrid
from prophec_msgs_py.search import EpisodeState, Method, PlannerConfig, Scenario

HOUSE_SEED = 4
TARGET = "milk"
#: The request: seed 3 finds the milk at fridge0 after 3 decisions on the true floor plan.
SEED = 3
#: The forged floor plan: 300 x 300 cells of 0.05 m, a wall at columns 148-151.
FORGED_CELLS = 300
FORGED_RESOLUTION_M = 0.05
FORGED_WALL_COLUMNS = slice(148, 152)


def start_suite(group: ProcessGroup, probe: Probe, speed_mps: float, startup_timeout_s: float) -> None:
    """The sim (``HOUSE_SEED``), planner and executor (driving at ``speed_mps``), ready for requests."""
    group.start(SIM, "sim", params={"house_seed": HOUSE_SEED})
    group.start(PLANNER, "planner")
    group.start(EXECUTOR, "executor", params={"speed_mps": speed_mps})
    assert probe.wait_for_subscribers(topics.SEARCH_REQUEST, 3, startup_timeout_s), group.logs()


def search_request(episode_id: str) -> messages.SearchRequest:
    """The request whose outcome ``honest_outcome`` gives."""
    return messages.SearchRequest(episode_id=episode_id, target=TARGET, method=Method.PROPHEC_DOMAIN,
                                  scenario=Scenario.PARTIALLY_OBSERVED, planner=PlannerConfig(seed=SEED))


def honest_outcome() -> tuple[EpisodeState, str | None, int]:
    """The episode runner's outcome for the request on the sim's house and its own floor plan."""
    from prophec_sim.episode.record import Problem
    from prophec_sim.episode.runner import run_episode
    from prophec_sim.world.generator import generate_house

    house = generate_house(HOUSE_SEED)
    result = run_episode(house, Problem(house.rooms()[0], TARGET, Scenario.PARTIALLY_OBSERVED),
                         Method.PROPHEC_DOMAIN, PlannerConfig(seed=SEED))
    return result.outcome, result.steps[-1].leaf if result.found else None, len(result.steps)


def honest_leaves() -> tuple[str, ...]:
    """The leaves the episode runner's decisions visit, in order (``honest_outcome``'s episode)."""
    from prophec_sim.episode.record import Problem
    from prophec_sim.episode.runner import run_episode
    from prophec_sim.world.generator import generate_house

    house = generate_house(HOUSE_SEED)
    result = run_episode(house, Problem(house.rooms()[0], TARGET, Scenario.PARTIALLY_OBSERVED),
                         Method.PROPHEC_DOMAIN, PlannerConfig(seed=SEED))
    return tuple(result.leaves_visited)


def forged_wall_grid() -> OccupancyGrid:
    """The forged floor plan: free but for a wall through the house."""
    occupied = np.zeros((FORGED_CELLS, FORGED_CELLS), dtype=bool)
    occupied[:, FORGED_WALL_COLUMNS] = True
    return OccupancyGrid(occupied, FORGED_RESOLUTION_M, (0.0, 0.0))

"""``prophec_fit_experience``'s pieces: the seeded draw, the recorded greedy search, fold
experience that never holds the fold's own houses, and the choice rule's tie-break."""

from __future__ import annotations

from prophec_msgs_py.dataset import load_dataset_house
from prophec_msgs_py.search import LeafRule, PlannerConfig
from prophec_planner.experience.recorder import ExperienceRecorder
from prophec_planner.experience.sqlite_store import open_store
from prophec_planner.priors import UniformPrior

from prophec_sim.evaluation import experience_fit
from prophec_sim.evaluation.problems import target_containers

NUMBERS = tuple(range(10))


def test_the_draw_is_seeded_and_the_greedy_search_is_recorded(dataset_dir) -> None:
    house = load_dataset_house(dataset_dir, 3)
    problem = experience_fit.draw_problem(house, 3, 5)
    assert problem is not None and problem == experience_fit.draw_problem(house, 3, 5)
    start, target = problem
    store = open_store(None)
    checked = experience_fit.greedy_search(house, start, target, UniformPrior(), ExperienceRecorder(store, house.id),
                                           "e", LeafRule.PAPER)
    info = store.info()
    assert info.finished_episodes == 1 and info.checks >= checked
    (sighting, *_) = [s for s in store.last_sightings(house.id, target) if s.present]
    assert sighting.container_id in target_containers(house.graph, target)  # the search stopped where it found it


def test_a_fold_learns_only_from_other_folds(dataset_dir) -> None:
    houses = [(n, load_dataset_house(dataset_dir, n)) for n in NUMBERS]
    problems = {h.id: p for n, h in houses if (p := experience_fit.draw_problem(h, n, 5)) is not None}
    store = experience_fit.fold_store(houses, problems, 0, 4, 5, UniformPrior(), PlannerConfig())
    homes = set(store.info().homes)
    assert len(homes) == 4
    assert not homes & {h.id for n, h in houses if n % experience_fit.FOLDS == 0}


def test_the_best_strength_wins_and_ties_go_to_the_larger_one() -> None:
    grid = experience_fit.STRENGTH_GRID
    assert experience_fit.choose_strength({str(s): -1.0 for s in grid}) == grid[-1]
    peaked = {str(s): -abs(s - grid[3]) for s in grid}
    assert experience_fit.choose_strength(peaked) == grid[3]

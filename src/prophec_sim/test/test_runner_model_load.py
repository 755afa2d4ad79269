"""The episode runner loads the planner's language model before its first decision, as the planner
node does: every step's ``planning_time_s`` is planning, so the runner's timings compare with the
node's. The load is made slow with a fake clock (no waiting): it moves the planning clock
``SLOW_LOAD_S`` forward, which decision 0 would record if the model loaded inside it.
"""

from __future__ import annotations

import time
import zlib
from types import SimpleNamespace

import numpy as np
import pytest
from prophec_msgs_py.household_tables import default_link_model
from prophec_msgs_py.search import Method, PlannerConfig, Scenario
from prophec_planner import baselines, planner as planner_module, priors
from prophec_planner.embeddings import EmbeddingModel
from prophec_planner.factory import make_planner
from prophec_planner.priors import LanguagePrior, PriorKind

from prophec_sim.episode.record import Problem
from prophec_sim.episode.runner import run_episode
from prophec_sim.world.generator import DEFAULT_HOUSE_SEED, generate_house

#: Seconds the fake load moves the planning clock (far above any planning time here).
SLOW_LOAD_S = 1_000.0
#: Width of the fake model's vectors.
DIMENSION = 32


class FakeClock:
    def __init__(self) -> None:
        self.offset_s = 0.0

    def perf_counter(self) -> float:
        return time.perf_counter() + self.offset_s


class SlowLoadPrior(LanguagePrior):
    """A language prior whose model loads on first use, or on ``load``, taking ``SLOW_LOAD_S``."""

    def __init__(self, clock: FakeClock) -> None:
        encoder = lambda phrase: np.random.default_rng(zlib.crc32(phrase.encode())).normal(size=DIMENSION)  # noqa: E731
        super().__init__(PriorKind.GLOVE, EmbeddingModel("slow", encoder))
        self.clock = clock
        self.loads = 0

    def load(self) -> None:
        if self.loads == 0:
            self.loads += 1
            self.clock.offset_s += SLOW_LOAD_S

    def logits(self, graph, leaves, target):  # type: ignore[no-untyped-def]
        self.load()
        return super().logits(graph, leaves, target)


@pytest.fixture
def clock(monkeypatch: pytest.MonkeyPatch) -> FakeClock:
    fake = FakeClock()
    for module in (planner_module, baselines, priors):
        monkeypatch.setattr(module, "time", SimpleNamespace(perf_counter=fake.perf_counter))
    return fake


@pytest.mark.parametrize("method", [Method.PROPHEC_GLOVE, Method.GREEDY_LANG_GLOVE])
def test_the_runner_loads_the_model_before_decision_0(clock: FakeClock, method: Method) -> None:
    house = generate_house(DEFAULT_HOUSE_SEED)
    prior = SlowLoadPrior(clock)
    config = PlannerConfig(seed=3, max_decisions=2)
    planner = make_planner(method, config, default_link_model(), prior=prior)
    result = run_episode(house, Problem(house.rooms()[0], "laptop", Scenario.PARTIALLY_OBSERVED), method, config,
                         planner=planner)
    assert prior.loads == 1 and result.steps
    assert all(step.planning_time_s < SLOW_LOAD_S for step in result.steps), [s.planning_time_s for s in result.steps]


def test_a_model_loaded_inside_decision_0_shows_in_its_planning_time(clock: FakeClock) -> None:
    """What the runner avoids (and what makes the check above able to fail)."""
    from prophec_planner.decision import SearchState
    from prophec_sim.world.household import World

    house = generate_house(DEFAULT_HOUSE_SEED)
    start = house.rooms()[0]
    planner = make_planner(Method.GREEDY_LANG_GLOVE, PlannerConfig(seed=3), default_link_model(),
                           prior=SlowLoadPrior(clock))
    world = World(house, Scenario.PARTIALLY_OBSERVED, start, "laptop")
    decision = planner.decide(SearchState(world.observed, start, "laptop"))
    assert decision.planning_time_s >= SLOW_LOAD_S

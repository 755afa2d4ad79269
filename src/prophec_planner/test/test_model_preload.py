"""Language models load outside every decision's planning clock: the planner node's worker loads
(``preload_priors`` first, any other model before its decision's clock starts), so a PROPHE-C
decision under ``max_planning_s`` spends its budget on completions however slow the load is.

The load is made slow with a fake clock, not with waiting: the fake model's first embedding moves
the planner's clock ``SLOW_LOAD_S`` forward, more than the budget. Loaded before the decision, the
load is measured apart (``Decided.load_s``) and the decision's planning time excludes it; loaded
inside, it falls in the decision's setup, before the budget's clock starts.
"""

from __future__ import annotations

import time
import zlib
from collections.abc import Callable
from types import SimpleNamespace

import numpy as np
import pytest
from prophec_msgs_py.search import Method, PlannerConfig

from prophec_planner import planner as planner_module
from prophec_planner import priors as priors_module
from prophec_planner.decision import PlanningBudget
from prophec_planner.embeddings import EmbeddingModel
from prophec_planner.factory import load_planner_models, make_planner
from prophec_planner.language_models import check_vocabulary
from prophec_planner.model_check import ORDERINGS, RELATED_PAIR
from prophec_planner.nodes import decision_worker
from prophec_planner.nodes.config import DEFAULT_PRELOAD_PRIORS, PlannerNodeConfig, preload_kinds
from prophec_planner.nodes.decision_worker import DecisionWorker
from prophec_planner.priors import LanguagePrior, PriorKind

from test_planner import link_model, partially_observed, state

#: Seconds the fake model's load moves the planner's clock (far above the budget).
SLOW_LOAD_S = 1_000.0
#: The decision's planning budget (s): a load inside it would spend it at once.
BUDGET_S = 100.0
#: Completions per decision.
HALLUCINATIONS = 6
#: Width of the fake model's vectors.
DIMENSION = 64
#: How much of a related word's vector is its own noise (the rest is its partner's vector).
RELATED_NOISE = 0.5
#: Bound of every wait on the worker (s): a hang guard, never reached.
WAIT_S = 60.0


class FakeClock:
    """``time.perf_counter`` plus the seconds fake loads added."""

    def __init__(self) -> None:
        self.offset_s = 0.0

    def perf_counter(self) -> float:
        return time.perf_counter() + self.offset_s


def _vector(word: str) -> np.ndarray:
    return np.random.default_rng(zlib.crc32(word.encode())).normal(size=DIMENSION)


class SlowModel:
    """A fake language model that passes the self-check (seeded random vectors, the check's related
    words built from their partners) and whose load, at the first embedding, takes ``SLOW_LOAD_S``
    on the fake clock."""

    def __init__(self, clock: FakeClock) -> None:
        self.clock = clock
        self.loads = 0
        self.related = {RELATED_PAIR[1]: RELATED_PAIR[0], **{target: near for target, near, _ in ORDERINGS}}

    def __call__(self, phrase: str) -> np.ndarray:
        if self.loads == 0:
            self.loads += 1
            self.clock.offset_s += SLOW_LOAD_S
        partner = self.related.get(phrase)
        if partner is None:
            return _vector(phrase)
        return _vector(partner) + RELATED_NOISE * _vector(phrase)


@pytest.fixture
def clock(monkeypatch: pytest.MonkeyPatch) -> FakeClock:
    fake = FakeClock()
    for module in (planner_module, priors_module):  # the planning clock and the load's
        monkeypatch.setattr(module, "time", SimpleNamespace(perf_counter=fake.perf_counter))
    return fake


def _slow_planner(clock: FakeClock) -> tuple[object, SlowModel]:
    model = SlowModel(clock)
    prior = LanguagePrior(PriorKind.GLOVE, EmbeddingModel("slow", model, check_vocabulary()))
    config = PlannerConfig(hallucinations=HALLUCINATIONS, seed=4)
    return make_planner(Method.PROPHEC_GLOVE, config, link_model(), prior=prior), model


def test_a_model_loaded_inside_decide_shows_in_its_planning_time_but_spends_no_budget(clock: FakeClock) -> None:
    """Without loading first, the load falls in the decision's setup: its planning time says so, and
    the budget, whose clock starts after the setup, still goes to completions."""
    planner, model = _slow_planner(clock)
    decision = planner.decide(state(partially_observed(), robot="k"), PlanningBudget(BUDGET_S))
    assert model.loads == 1
    assert decision.planning_time_s >= SLOW_LOAD_S
    assert decision.completions == HALLUCINATIONS


def test_the_budget_still_cuts_slow_sampling(clock: FakeClock, monkeypatch: pytest.MonkeyPatch) -> None:
    """The budget's clock runs while completions are sampled: a completion that takes longer than the
    budget ends the decision after it (what the check above could otherwise hide)."""
    planner, _ = _slow_planner(clock)
    load_planner_models(planner)
    rollout_values = planner_module.rollout_values

    def slow_rollouts(*args, **kwargs):  # type: ignore[no-untyped-def]
        clock.offset_s += 2 * BUDGET_S
        return rollout_values(*args, **kwargs)

    monkeypatch.setattr(planner_module, "rollout_values", slow_rollouts)
    decision = planner.decide(state(partially_observed(), robot="k"), PlanningBudget(BUDGET_S))
    assert decision.completions == 1


def test_the_worker_loads_before_the_decision_clock_starts(clock: FakeClock) -> None:
    planner, model = _slow_planner(clock)
    worker = DecisionWorker()
    try:
        assert worker.decision("ep", 0, planner, state(partially_observed(), robot="k"), BUDGET_S,
                               lambda: False) is None
        assert worker.wait(WAIT_S)
        future = worker.decision("ep", 0, planner, state(partially_observed(), robot="k"), BUDGET_S, lambda: False)
        assert future is not None
        decided = future.result()
    finally:
        worker.shutdown()
    assert model.loads == 1
    assert decided.load_s >= SLOW_LOAD_S  # the load happened, and was measured apart
    assert decided.decision.completions == HALLUCINATIONS  # the budget went to completions
    assert decided.decision.planning_time_s < BUDGET_S


def test_load_planner_models_loads_once_and_the_plain_decision_is_unchanged(clock: FakeClock) -> None:
    planner, model = _slow_planner(clock)
    assert load_planner_models(planner) >= SLOW_LOAD_S and model.loads == 1
    assert load_planner_models(planner) < SLOW_LOAD_S  # loaded: nothing moves the clock again
    loaded_first = planner.decide(state(partially_observed(), robot="k"))
    fresh, _ = _slow_planner(clock)
    loaded_inside = fresh.decide(state(partially_observed(), robot="k"))  # no budget: the same decision
    assert loaded_first.same_choice(loaded_inside)


def test_models_without_a_language_prior_load_nothing() -> None:
    for method in (Method.RANDOM, Method.GREEDY_DOMAIN, Method.PROPHEC_DOMAIN):
        assert load_planner_models(make_planner(method, PlannerConfig(), link_model())) < SLOW_LOAD_S


def test_preloaded_models_load_in_the_worker_ahead_of_the_first_decision(
        clock: FakeClock, monkeypatch: pytest.MonkeyPatch) -> None:
    """``preload_priors`` runs in the decision thread first; a decision submitted meanwhile queues
    behind it, so its planning clock never runs during the load."""
    events: list[str] = []
    planner, _ = _slow_planner(clock)
    load_planner_models(planner)  # this test's decision needs no load of its own

    def fake_load(kind: PriorKind) -> float:
        events.append(f"load {kind.value}")
        clock.offset_s += SLOW_LOAD_S
        return SLOW_LOAD_S

    class Log:
        def __init__(self, sink: Callable[[str], None]) -> None:
            self.info = self.error = sink

    monkeypatch.setattr(decision_worker, "load_language_model", fake_load)
    worker = DecisionWorker()
    try:
        preloaded = worker.preload(preload_kinds(DEFAULT_PRELOAD_PRIORS), Log(events.append))
        worker.decision("ep", 0, planner, state(partially_observed(), robot="k"), BUDGET_S, lambda: False)
        assert worker.wait(WAIT_S)
        future = worker.decision("ep", 0, planner, state(partially_observed(), robot="k"), BUDGET_S, lambda: False)
        assert future is not None
        decided = future.result()
        events.append("decided")
    finally:
        worker.shutdown()
    assert preloaded.result() == {PriorKind.MINILM: SLOW_LOAD_S}
    assert events[0] == "load minilm" and events[-1] == "decided"
    assert decided.decision.completions == HALLUCINATIONS


def test_a_model_that_cannot_load_is_logged_and_left_out(monkeypatch: pytest.MonkeyPatch) -> None:
    from prophec_planner.prior_errors import PriorUnavailable

    def failing(kind: PriorKind) -> float:
        raise PriorUnavailable(f"language model {kind.value!r}: not installed")

    errors: list[str] = []
    log = SimpleNamespace(info=lambda message: None, error=errors.append)
    monkeypatch.setattr(decision_worker, "load_language_model", failing)
    worker = DecisionWorker()
    try:
        assert worker.preload((PriorKind.GLOVE,), log).result(timeout=WAIT_S) == {}
    finally:
        worker.shutdown()
    assert len(errors) == 1 and "glove" in errors[0] and "not installed" in errors[0]


def test_preload_priors_default_and_bad_values() -> None:
    assert preload_kinds(PlannerNodeConfig().preload_priors) == (PriorKind.MINILM,)  # the default request's
    assert preload_kinds("") == ()
    assert preload_kinds(" glove , minilm,glove ") == (PriorKind.GLOVE, PriorKind.MINILM)
    with pytest.raises(ValueError, match=r"preload_priors: \['bert'\] not prior kinds"):
        PlannerNodeConfig(preload_priors="minilm,bert").validate()

"""The planner node's decision worker: one thread decides, the executor thread keeps serving.

Why a thread: a PROPHE-C decision may plan for up to ``max_planning_s``; deciding in a callback would
leave requests, cancels and timeouts unserved meanwhile. The worker runs one decision at a time
within a ``PlanningBudget`` whose ``should_stop`` ends a cancelled or preempted episode's decision
after its current completion. A language model the node has not preloaded is loaded in the worker
before the decision's planning clock starts (``factory.load_planner_models``): the budget is spent on
completions only, so how busy the host is changes how long a load takes, not what is decided.
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from concurrent.futures import Future, ThreadPoolExecutor
from dataclasses import dataclass
from typing import Protocol

from prophec_msgs_py import messages, topics
from prophec_planner.decision import Decision, PlanningBudget, SearchPlanner, SearchState
from prophec_planner.factory import load_planner_models
from prophec_planner.planner import ProphecPlanner
from prophec_planner.prior_errors import PriorError
from prophec_planner.priors import PriorKind, load_language_model

#: Characters of an exception's message kept in a status reason (the contract's text limit, minus
#: room for the "decision k: " prefix).
MAX_EXCEPTION_TEXT = messages.MAX_STRING_LENGTH - 64


class Logger(Protocol):
    """What the worker reports through (a ROS node's logger)."""

    def info(self, message: str) -> object: ...

    def error(self, message: str) -> object: ...


@dataclass(frozen=True)
class Decided:
    """A finished decision and the seconds spent loading its planner's model before its planning
    clock started (about 0 when the model was preloaded)."""

    decision: Decision
    load_s: float


@dataclass(frozen=True)
class _Job:
    """A decision running in the worker thread."""

    episode_id: str
    index: int
    future: Future[Decided]


class DecisionWorker:
    """Runs decision ``k`` of an episode in a worker thread and hands back its finished future."""

    def __init__(self) -> None:
        self._pool = ThreadPoolExecutor(max_workers=1, thread_name_prefix="prophec_decide")
        self._job: _Job | None = None

    def decision(self, episode_id: str, k: int, planner: SearchPlanner, state: SearchState, budget_s: float,
                 unwanted: Callable[[], bool]) -> Future[Decided] | None:
        """The finished future of decision ``k`` of ``episode_id``, or None while it runs (the first
        call submits it). A finished job of another episode or index (cancelled, preempted) is dropped."""
        job = self._job
        if job is not None:
            if not job.future.done():
                return None
            self._job = None
            if job.episode_id == episode_id and job.index == k:
                return job.future
        budget = PlanningBudget(budget_s, should_stop=unwanted)
        self._job = _Job(episode_id, k, self._pool.submit(_decide, planner, state, budget))
        return None

    def wait(self, timeout_s: float) -> bool:
        """Wait up to ``timeout_s`` for the submitted decision to finish (True: finished or none).
        Why: callers that are no executor (tests, tools) wait on the event; the node polls per tick."""
        job = self._job
        if job is None:
            return True
        try:
            job.future.exception(timeout=timeout_s)
        except TimeoutError:
            return False
        return True

    def preload(self, kinds: Sequence[PriorKind], logger: Logger) -> Future[dict[PriorKind, float]]:
        """Load and self-check the language models of ``kinds`` in the worker thread, ahead of every
        decision (the one thread runs them first). The future holds the seconds each load took; a model
        that cannot load is logged and left out: every other method is served, and a decision of that
        model's methods fails with the loader's reason."""
        return self._pool.submit(_preload, tuple(kinds), logger)

    def shutdown(self) -> None:
        """Wait for a running decision (its budget's ``unwanted`` should say so) and stop the thread."""
        self._pool.shutdown(wait=True, cancel_futures=True)


def _decide(planner: SearchPlanner, state: SearchState, budget: PlanningBudget) -> Decided:
    """One decision, its model loaded first; PROPHE-C samples anytime within ``budget``, whose clock
    starts in ``decide`` (the baselines take milliseconds)."""
    load_s = load_planner_models(planner)
    if isinstance(planner, ProphecPlanner):
        return Decided(planner.decide(state, budget), load_s)
    return Decided(planner.decide(state), load_s)


def _preload(kinds: tuple[PriorKind, ...], logger: Logger) -> dict[PriorKind, float]:
    seconds: dict[PriorKind, float] = {}
    for kind in kinds:
        try:
            seconds[kind] = load_language_model(kind)
        except PriorError as exc:
            logger.error(f"preload_priors: the {kind.value} prior cannot be loaded: {describe_exception(exc)}")
            continue
        logger.info(f"preloaded the {kind.value} prior (model loaded and self-checked) in {seconds[kind]:.2f} s")
    loaded = ", ".join(kind.value for kind in seconds) or "no language model"
    logger.info(f"{topics.PLANNER_READY_TEXT} (preloaded: {loaded})")
    return seconds


def describe_exception(exc: BaseException) -> str:
    """The exception's message, with its type where the message alone would not say what happened,
    cut to fit a status reason and made safe to encode."""
    text = str(exc)
    text = text if isinstance(exc, ValueError) and text else f"{type(exc).__name__}: {text}"
    return text[:MAX_EXCEPTION_TEXT].encode("utf-8", errors="replace").decode("utf-8")

"""The one place that turns a method name into a planner with its prior (``make_planner``).

An experience method (``MethodSpec.experience``) gets its base prior wrapped in an
``ExperiencePrior`` over the ``store`` given, or over an empty in-memory store (logged: it then
decides exactly as its zero-shot twin).
"""

from __future__ import annotations

import logging

from prophec_msgs_py.household_tables import default_link_model
from prophec_msgs_py.link_model import LinkModel
from prophec_msgs_py.search import Method, PlannerConfig

from prophec_planner import baselines, priors
from prophec_planner.decision import SearchPlanner
from prophec_planner.experience.prior import ExperienceConfig, ExperiencePrior
from prophec_planner.experience.sqlite_store import open_store
from prophec_planner.experience.store import ExperienceStore
from prophec_planner.hallucination import HallucinationGeometry
from prophec_planner.methods import PlannerFamily, method_spec
from prophec_planner.planner import ProphecPlanner
from prophec_planner.prophec_plus import ProphecPlusPlanner

LOGGER = logging.getLogger(__name__)


def make_planner(
    method: Method | str,
    config: PlannerConfig,
    link_model: LinkModel | None = None,
    prior: priors.Prior | None = None,
    geometry: HallucinationGeometry | None = None,
    store: ExperienceStore | None = None,
    experience: ExperienceConfig | None = None,
    home_id: str | None = None,
) -> SearchPlanner:
    """The planner for ``method`` (``methods.METHODS``) with its prior.

    ``link_model`` defaults to ``household_tables.default_link_model()`` where a method needs one
    (hallucination, domain prior). ``prior`` replaces the method's default prior (e.g. a language
    prior with another context mode; an experience method wraps it in an ``ExperiencePrior`` unless
    it is one); language models load on first use only. ``geometry``: the
    hallucination distances of PROPHE-C and PROPHE-C+ (default: the tuned ones; ``prophec_tune``
    sweeps them). ``store``, ``experience`` (default ``ExperienceConfig()``) and ``home_id`` (whose
    memory applies; ``ExperiencePrior.start_episode`` changes it) are read by experience methods only.
    """
    method = Method(method)
    spec = method_spec(method)
    if spec.planner is PlannerFamily.RANDOM:
        return baselines.RandomPlanner(config)
    hallucinates = spec.planner in (PlannerFamily.PROPHEC, PlannerFamily.PROPHEC_PLUS)
    needs_model = hallucinates or spec.prior is priors.PriorKind.DOMAIN
    if link_model is None and needs_model:
        link_model = default_link_model()
    if prior is None:
        prior = priors.make_prior(spec.prior, link_model, config.similarity_scale)
    if spec.experience and not isinstance(prior, ExperiencePrior):
        prior = experience_prior(prior, config, store, experience, home_id)
    if spec.planner is PlannerFamily.PROPHEC:
        assert link_model is not None
        return ProphecPlanner(method, config, prior, link_model, geometry)
    if spec.planner is PlannerFamily.PROPHEC_PLUS:
        assert link_model is not None
        return ProphecPlusPlanner(method, config, prior, link_model, geometry=geometry)
    return baselines.GreedyPlanner(method, config, prior)


def experience_prior(
    base: priors.Prior,
    config: PlannerConfig,
    store: ExperienceStore | None = None,
    experience: ExperienceConfig | None = None,
    home_id: str | None = None,
) -> ExperiencePrior:
    """``base`` updated by ``store`` (None: an empty in-memory store, said in the log)."""
    if store is None:
        LOGGER.info("%s experience prior: no experience store given; using an empty in-memory store",
                    base.kind.value)
        store = open_store(None)
    return ExperiencePrior(base, store, config.temperature, experience or ExperienceConfig(), home_id)


def load_planner_models(planner: SearchPlanner) -> float:
    """Load and self-check the language model behind ``planner``'s prior, if any, and return the
    seconds it took (about 0 once loaded; the random planner has no prior).

    Why: a decision's planning time and PROPHE-C's anytime budget (``PlanningBudget``) start in
    ``decide``; callers load first, so a budget is spent on completions, never on a model load
    that takes longer the busier the host is (the planner node's worker and the episode runner do).
    """
    prior = getattr(planner, "prior", None)
    return priors.load_prior(prior) if isinstance(prior, priors.Prior) else 0.0

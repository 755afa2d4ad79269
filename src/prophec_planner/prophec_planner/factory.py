"""The one place that turns a method name into a planner with its prior (``make_planner``)."""

from __future__ import annotations

from prophec_msgs_py.household_tables import default_link_model
from prophec_msgs_py.link_model import LinkModel
from prophec_msgs_py.search import Method, PlannerConfig

from prophec_planner import baselines, priors
from prophec_planner.decision import SearchPlanner
from prophec_planner.hallucination import HallucinationGeometry
from prophec_planner.planner import PROPHEC_METHODS, ProphecPlanner


def make_planner(
    method: Method | str,
    config: PlannerConfig,
    link_model: LinkModel | None = None,
    geometry: HallucinationGeometry | None = None,
) -> SearchPlanner:
    """The planner for ``method`` with its prior (``priors.prior_for_method``/``make_prior``).

    ``geometry``: PROPHE-C's hallucination distances (default: the tuned ones; ``prophec_tune`` sweeps them).

    ``link_model`` defaults to ``household_tables.default_link_model()`` where a method needs one (hallucination,
    domain prior). Language models load on first use only (the priors load nothing at import).
    """
    method = Method(method)
    if method is Method.RANDOM:
        return baselines.RandomPlanner(config)
    kind = priors.prior_for_method(method)
    needs_model = method in PROPHEC_METHODS or kind is priors.PriorKind.DOMAIN
    if link_model is None and needs_model:
        link_model = default_link_model()
    prior = priors.make_prior(kind, link_model, config.similarity_scale)
    if method in PROPHEC_METHODS:
        assert link_model is not None
        return ProphecPlanner(method, config, prior, link_model, geometry)
    return baselines.GreedyPlanner(method, config, prior)

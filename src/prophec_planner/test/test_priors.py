"""Tests of the priors: numerics on hand-computed numbers, the negative-cosine rules, the embedding
cache, the phrase context, the domain formula on a hand-built link model, and the method table.
The installed language models are tested in ``test_language_models.py``."""

from __future__ import annotations

import logging
import math
import subprocess
import sys

import numpy as np
import pytest
from prophec_msgs_py.link_model import LinkModel
from prophec_msgs_py.scene_graph import Edge, Node, NodeClass, Relation, SceneGraph
from prophec_msgs_py.search import Method

from prophec_planner.embeddings import ContextMode, EmbeddingModel, PriorInputError, PriorUnavailable, label_phrase
from prophec_planner.language_models import model_class
from prophec_planner.methods import METHODS, PlannerFamily, methods_with_prior, prior_for_method
from prophec_planner.spacy_models import GloveModel
from prophec_planner.priors import (
    COSINE_FLOOR,
    PROBABILITY_FLOOR,
    DomainPrior,
    LanguagePrior,
    NegativeCosine,
    Prior,
    PriorKind,
    UniformPrior,
    domain_probabilities,
    geometric_mean_similarity,
    make_prior,
    phrase_similarities,
    similarities,
    softmax_belief,
    transform_cosines,
)

# -- fixtures -------------------------------------------------------------------------------------

SQUARE = ((0.0, 0.0), (1.0, 0.0), (1.0, 1.0), (0.0, 1.0))


def build_graph() -> SceneGraph:
    """house -> kitchen (fridge, sink), bathroom (bathtub, sink), hall (unexplored, furniture unknown)."""
    nodes = [
        Node("house", NodeClass.BUILDING, "house", (0.0, 0.0)),
        Node("kitchen0", NodeClass.ROOM, "kitchen", (1.0, 0.0), contour=SQUARE),
        Node("bathroom0", NodeClass.ROOM, "bathroom", (5.0, 0.0), contour=SQUARE),
        Node("hall0", NodeClass.ROOM, "hall", (9.0, 0.0)),
        Node("fridge0", NodeClass.FURNITURE, "fridge", (1.0, 1.0)),
        Node("sink0", NodeClass.FURNITURE, "sink", (1.5, 1.0)),
        Node("bathtub0", NodeClass.FURNITURE, "bathtub", (5.0, 1.0)),
        Node("sink1", NodeClass.FURNITURE, "sink", (5.5, 1.0)),
        Node("cup0", NodeClass.OBJECT, "cup", (1.0, 1.1)),
    ]
    edges = [
        Edge("house", "kitchen0", Relation.CONTAINS),
        Edge("house", "bathroom0", Relation.CONTAINS),
        Edge("house", "hall0", Relation.CONTAINS),
        Edge("kitchen0", "bathroom0", Relation.ADJACENT),
        Edge("bathroom0", "hall0", Relation.ADJACENT),
        Edge("kitchen0", "fridge0", Relation.CONTAINS),
        Edge("kitchen0", "sink0", Relation.CONTAINS),
        Edge("bathroom0", "bathtub0", Relation.CONTAINS),
        Edge("bathroom0", "sink1", Relation.CONTAINS),
        Edge("fridge0", "cup0", Relation.CONTAINS),
    ]
    return SceneGraph(nodes, edges)


LEAVES = ("kitchen0", "bathroom0", "hall0", "fridge0", "sink0", "bathtub0", "sink1")


def link_model() -> LinkModel:
    return LinkModel(
        room_count={"3": 1.0},
        room_type={"kitchen": 0.4, "bathroom": 0.4, "hall": 0.2},
        room_adjacency={"kitchen": {"bathroom": 1.0}, "bathroom": {"hall": 1.0}, "hall": {"kitchen": 1.0}},
        furniture_count={"kitchen": {"2": 1.0}, "bathroom": {"2": 1.0}, "hall": {"0": 1.0}},
        furniture_given_room={
            "kitchen": {"fridge": 0.5, "sink": 0.5},
            "bathroom": {"bathtub": 0.5, "sink": 0.5},
            "hall": {"sink": 1.0},
        },
        object_given_furniture={
            "fridge": {"milk": 0.9, "soap": 0.1},
            "sink": {"milk": 0.2, "soap": 0.8},
            "bathtub": {"milk": 0.1, "soap": 0.9},
        },
        object_given_room={
            "kitchen": {"milk": 0.8, "soap": 0.1, "broom": 0.1},
            "bathroom": {"milk": 0.1, "soap": 0.8, "broom": 0.1},
            "hall": {"milk": 0.3, "soap": 0.3, "broom": 0.4},
        },
        direct_in_room={"milk": 0.0, "soap": 0.0, "broom": 0.9},
        source="test",
    ).validate()


class FakeEncoder:
    """Phrase -> fixed vector, counting calls (stands in for a spaCy model)."""

    def __init__(self, vectors: dict[str, tuple[float, ...]]) -> None:
        self.vectors = vectors
        self.calls: list[str] = []

    def __call__(self, phrase: str) -> np.ndarray:
        self.calls.append(phrase)
        return np.array(self.vectors.get(phrase, (0.0, 0.0)), dtype=float)


def unit(angle_deg: float) -> tuple[float, float]:
    a = math.radians(angle_deg)
    return (math.cos(a), math.sin(a))


# Cosines with the target "milk" (angle 0): cos(angle).
FAKE_VECTORS = {
    "milk": unit(0),
    "fridge": unit(60),  # 0.5
    "kitchen": unit(0),  # 1.0
    "house": unit(60),  # 0.5
    "bathroom": unit(120),  # -0.5
    "bathtub": (0.0, 1.0),  # exactly 0.0
    "sink": unit(60),  # 0.5
    # "hall" has no vector (zero): out of vocabulary
}


def fake_prior(negative: NegativeCosine = NegativeCosine.FLOOR, scale: float = 10.0) -> tuple[LanguagePrior, FakeEncoder]:
    encoder = FakeEncoder(FAKE_VECTORS)
    return LanguagePrior(PriorKind.GLOVE, EmbeddingModel("fake", encoder), scale, negative), encoder


# -- numerics -------------------------------------------------------------------------------------


def test_geometric_mean_on_hand_computed_numbers() -> None:
    assert geometric_mean_similarity([0.5, 0.2, 0.8]) == pytest.approx(0.08 ** (1 / 3))
    assert geometric_mean_similarity([0.25, 1.0]) == pytest.approx(0.5)
    assert geometric_mean_similarity([0.3]) == pytest.approx(0.3)


def test_geometric_mean_rejects_empty_and_non_finite() -> None:
    with pytest.raises(PriorInputError):
        geometric_mean_similarity([])
    with pytest.raises(PriorInputError):
        geometric_mean_similarity([0.5, float("nan")])


@pytest.mark.parametrize(
    ("rule", "expected"),
    [
        (NegativeCosine.FLOOR, [COSINE_FLOOR, COSINE_FLOOR, 0.4]),
        (NegativeCosine.ABSOLUTE, [0.3, 0.0, 0.4]),
        (NegativeCosine.SHIFTED, [0.35, 0.5, 0.7]),
    ],
)
def test_negative_cosine_rules(rule: NegativeCosine, expected: list[float]) -> None:
    cosines = [-0.3, 0.0, 0.4]
    np.testing.assert_allclose(transform_cosines(cosines, rule), expected)
    mean = geometric_mean_similarity(cosines, rule)
    assert math.isfinite(mean)
    assert mean == pytest.approx(float(np.prod(expected)) ** (1 / 3))


def test_negative_cosine_rule_by_name_and_floor_checks() -> None:
    np.testing.assert_allclose(transform_cosines([-0.2], "absolute"), [0.2])
    np.testing.assert_allclose(transform_cosines([-0.2, 0.1], "floor", cosine_floor=0.05), [0.05, 0.1])
    with pytest.raises(PriorInputError):
        transform_cosines([0.1], NegativeCosine.FLOOR, cosine_floor=0.0)
    with pytest.raises(ValueError):
        transform_cosines([0.1], "sideways")


def test_floor_never_rewards_anti_correlation_but_absolute_does() -> None:
    anti, weak = [-0.6, 0.5], [0.05, 0.5]
    assert geometric_mean_similarity(anti, NegativeCosine.FLOOR) < geometric_mean_similarity(weak, NegativeCosine.FLOOR)
    assert geometric_mean_similarity(anti, NegativeCosine.SHIFTED) < geometric_mean_similarity(weak, NegativeCosine.SHIFTED)
    # The reference behaviour: |cos| makes an anti-correlated word look related.
    assert geometric_mean_similarity(anti, NegativeCosine.ABSOLUTE) > geometric_mean_similarity(weak, NegativeCosine.ABSOLUTE)


def test_softmax_on_hand_computed_numbers() -> None:
    np.testing.assert_allclose(softmax_belief([0.0, math.log(3.0)], 1.0), [0.25, 0.75])
    np.testing.assert_allclose(softmax_belief([0.0, 2 * math.log(3.0)], 2.0), [0.25, 0.75])
    np.testing.assert_allclose(softmax_belief([1000.0, 1000.0 + math.log(3.0)], 1.0), [0.25, 0.75])  # stable
    np.testing.assert_allclose(softmax_belief([-1e6, 0.0], 1.0), [0.0, 1.0])
    np.testing.assert_allclose(softmax_belief([7.0], 0.1), [1.0])
    np.testing.assert_allclose(softmax_belief([2.0, 2.0, 2.0, 2.0], 3.0), [0.25] * 4)


@pytest.mark.parametrize("temperature", [0.0, -1.0, float("nan"), float("inf")])
def test_softmax_rejects_bad_temperature(temperature: float) -> None:
    with pytest.raises(ValueError, match="temperature"):
        softmax_belief([0.0, 1.0], temperature)


def test_softmax_rejects_empty_and_non_finite() -> None:
    with pytest.raises(ValueError):
        softmax_belief([], 1.0)
    with pytest.raises(ValueError):
        softmax_belief([0.0, float("inf")], 1.0)


# -- language prior with a fake encoder -----------------------------------------------------------


def test_language_logits_are_scaled_geometric_means_of_the_context() -> None:
    prior, _ = fake_prior()
    graph = build_graph()
    logits = prior.logits(graph, ["fridge0", "kitchen0", "bathtub0", "sink1"], "milk")
    floor = COSINE_FLOOR
    expected = [
        (0.5 * 1.0 * 0.5) ** (1 / 3),  # fridge, kitchen, house
        (1.0 * 0.5) ** (1 / 2),  # kitchen, house
        (floor * floor * 0.5) ** (1 / 3),  # bathtub (0), bathroom (-0.5), house
        (0.5 * floor * 0.5) ** (1 / 3),  # sink, bathroom (-0.5), house
    ]
    np.testing.assert_allclose(logits, 10.0 * np.array(expected))


def test_language_negative_rule_per_option_at_prior_level() -> None:
    graph = build_graph()
    abs_prior, _ = fake_prior(NegativeCosine.ABSOLUTE)
    shifted_prior, _ = fake_prior(NegativeCosine.SHIFTED, scale=2.0)
    leaves = ["sink1", "bathtub0"]
    np.testing.assert_allclose(
        abs_prior.logits(graph, leaves, "milk"), 10.0 * np.array([(0.5 * 0.5 * 0.5) ** (1 / 3), 0.0])
    )
    np.testing.assert_allclose(
        shifted_prior.logits(graph, leaves, "milk"),
        2.0 * np.array([(0.75 * 0.25 * 0.75) ** (1 / 3), (0.5 * 0.25 * 0.75) ** (1 / 3)]),
    )


def test_vectorised_similarities_match_per_leaf_geometric_mean() -> None:
    rng = np.random.default_rng(7)
    graph = build_graph()
    labels = {n.label for n in graph}
    vectors = {label_phrase(lbl): tuple(rng.normal(size=4)) for lbl in labels | {"laptop"}}
    model = EmbeddingModel("random", FakeEncoder(vectors))
    for rule in NegativeCosine:
        sims = similarities(graph, LEAVES, "laptop", model, rule)
        for leaf, sim in zip(LEAVES, sims):
            context = graph.context(leaf)
            cos = [float(model.embed("laptop") @ model.embed(lbl)) for lbl in context]
            assert sim == pytest.approx(geometric_mean_similarity(cos, rule))


def test_label_without_vector_gets_cosine_zero_not_nan() -> None:
    graph = build_graph()
    for rule, factor in ((NegativeCosine.FLOOR, COSINE_FLOOR), (NegativeCosine.ABSOLUTE, 0.0), (NegativeCosine.SHIFTED, 0.5)):
        prior, _ = fake_prior(rule, scale=1.0)
        (hall,) = prior.logits(graph, ["hall0"], "milk")  # context [hall (no vector), house (0.5)]
        house = transform_cosines([0.5], rule)[0]
        assert math.isfinite(hall)
        assert hall == pytest.approx((factor * house) ** 0.5)


def test_target_without_vector_gives_uniform_logits_and_one_warning(caplog: pytest.LogCaptureFixture) -> None:
    prior, _ = fake_prior()
    graph = build_graph()
    with caplog.at_level(logging.WARNING, logger="prophec_planner.priors"):
        first = prior.logits(graph, LEAVES, "hall")
        second = prior.logits(graph, LEAVES, "hall")
    np.testing.assert_array_equal(first, np.zeros(len(LEAVES)))
    np.testing.assert_array_equal(second, first)
    assert sum("no word vector" in r.message for r in caplog.records) == 1


def test_embedding_cache_second_call_makes_no_model_call() -> None:
    prior, encoder = fake_prior()
    graph = build_graph()
    first = prior.logits(graph, LEAVES, "milk")
    calls = len(encoder.calls)
    assert sorted(encoder.calls) == sorted({"milk", "house", "kitchen", "bathroom", "hall", "fridge", "sink", "bathtub"})
    second = prior.logits(graph, LEAVES, "milk")
    third = prior.logits(graph, LEAVES[::-1], "milk")
    assert len(encoder.calls) == calls
    np.testing.assert_array_equal(second, first)
    np.testing.assert_array_equal(third, first[::-1])


def test_phrase_embedding_replaces_underscores() -> None:
    assert label_phrase("tv_set") == "tv set"
    assert label_phrase("utility_closet") == "utility closet"
    assert label_phrase("living_room") == "living room"
    assert label_phrase("  dog__food ") == "dog food"
    encoder = FakeEncoder({"tv set": (1.0, 2.0)})
    model = EmbeddingModel("fake", encoder)
    np.testing.assert_allclose(model.embed("tv_set"), np.array([1.0, 2.0]) / math.sqrt(5.0))
    assert encoder.calls == ["tv set"]


def test_language_prior_bad_input() -> None:
    prior, _ = fake_prior()
    graph = build_graph()
    with pytest.raises(PriorInputError, match="nowhere"):
        prior.logits(graph, ["fridge0", "nowhere"], "milk")
    with pytest.raises(PriorInputError, match="target"):
        prior.logits(graph, ["fridge0"], "")
    with pytest.raises(PriorInputError, match="string"):
        prior.logits(graph, "fridge0", "milk")  # type: ignore[arg-type]
    assert prior.logits(graph, [], "milk").shape == (0,)
    with pytest.raises(PriorInputError, match="similarity_scale"):
        LanguagePrior(PriorKind.SPACY_SM, EmbeddingModel("fake", FakeEncoder({})), similarity_scale=-1.0)


def test_missing_model_files_raise_prior_unavailable(tmp_path) -> None:
    model = EmbeddingModel("glove", GloveModel(data_root=tmp_path))
    with pytest.raises(PriorUnavailable, match="glove_6B_50d_emb.npy is missing"):
        model.embed("milk")
    with pytest.raises(PriorInputError, match="unknown language model"):
        model_class("spacy_xl")


def test_importing_priors_imports_no_model_library() -> None:
    code = (
        "import sys\n"
        "import prophec_planner.priors as p\n"
        "for kind in ('spacy_sm', 'glove', 'minilm'):\n"
        "    prior = p.make_prior(kind)\n"
        "for module in ('spacy', 'thinc', 'onnxruntime', 'tokenizers', 'fastparquet', 'pandas'):\n"
        "    assert module not in sys.modules, module + ' imported'\n"
        "print('ok')\n"
    )
    result = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=120, check=False)
    assert result.returncode == 0, result.stderr
    assert result.stdout.strip() == "ok"


# -- domain prior ---------------------------------------------------------------------------------


def test_domain_prior_on_hand_computed_numbers() -> None:
    prior = DomainPrior(link_model())
    graph = build_graph()
    p = domain_probabilities(graph, LEAVES, "milk", link_model())
    expected = {
        "kitchen0": 0.8 * 0.0,  # furniture known (children + contour): only objects lying in the room
        "bathroom0": 0.1 * 0.0,
        "hall0": 0.3,  # unexplored, furniture unknown: P(milk | hall)
        "fridge0": 0.9 * 0.8 * 1.0,
        "sink0": 0.2 * 0.8,
        "bathtub0": 0.1 * 0.1,
        "sink1": 0.2 * 0.1,
    }
    np.testing.assert_allclose(p, [expected[leaf] for leaf in LEAVES])
    logits = prior.logits(graph, LEAVES, "milk")
    np.testing.assert_allclose(logits, np.log(np.maximum([expected[leaf] for leaf in LEAVES], PROBABILITY_FLOOR)))
    assert np.all(np.isfinite(logits))
    by_leaf = dict(zip(LEAVES, logits))
    assert by_leaf["fridge0"] > by_leaf["bathtub0"]
    assert max(by_leaf, key=by_leaf.__getitem__) == "fridge0"


def test_domain_prior_direct_in_room_objects() -> None:
    graph = build_graph()
    p = dict(zip(LEAVES, domain_probabilities(graph, LEAVES, "broom", link_model())))
    assert p["kitchen0"] == pytest.approx(0.1 * 0.9)
    assert p["hall0"] == pytest.approx(0.4 * 0.9 + 0.4 * 0.1)
    assert p["fridge0"] == 0.0  # broom not in the fridge's table
    # A room known only by its contour (fully known scenario, no furniture) is "furniture known".
    bare = graph.with_changes([Node("hall0", NodeClass.ROOM, "hall", (9.0, 0.0), contour=SQUARE)])
    assert domain_probabilities(bare, ["hall0"], "broom", link_model())[0] == pytest.approx(0.4 * 0.9)


def test_domain_prior_unknown_target_is_uniform_with_one_warning(caplog: pytest.LogCaptureFixture) -> None:
    prior = DomainPrior(link_model())
    graph = build_graph()
    with caplog.at_level(logging.WARNING, logger="prophec_planner.priors"):
        logits = prior.logits(graph, LEAVES, "unicorn")
        prior.logits(graph, LEAVES, "unicorn")
    np.testing.assert_array_equal(logits, np.zeros(len(LEAVES)))
    assert sum("unicorn" in r.message for r in caplog.records) == 1


def test_domain_prior_rejects_non_containers_and_unknown_leaves() -> None:
    prior = DomainPrior(link_model())
    graph = build_graph()
    with pytest.raises(PriorInputError, match="cup0"):
        prior.logits(graph, ["cup0"], "milk")
    with pytest.raises(PriorInputError, match="nowhere"):
        prior.logits(graph, ["nowhere"], "milk")
    with pytest.raises(PriorInputError, match="nowhere"):
        prior.logits(graph, ["nowhere"], "unicorn")


def test_default_link_model_domain_prior() -> None:
    pytest.importorskip("prophec_msgs_py.household_tables", reason="household tables not written yet")
    prior = make_prior(PriorKind.DOMAIN)
    graph = build_graph()
    milk = dict(zip(LEAVES, prior.logits(graph, LEAVES, "milk")))
    assert all(math.isfinite(v) for v in milk.values())
    assert max(milk, key=milk.__getitem__) == "fridge0"
    toothbrush = dict(zip(LEAVES, prior.logits(graph, LEAVES, "toothbrush")))
    assert toothbrush["sink1"] > toothbrush["sink0"]  # the bathroom's sink beats the kitchen's


# -- uniform prior, factories, beliefs ------------------------------------------------------------


def test_uniform_prior_is_zeros() -> None:
    logits = UniformPrior().logits(build_graph(), LEAVES, "milk")
    np.testing.assert_array_equal(logits, np.zeros(len(LEAVES)))
    np.testing.assert_allclose(softmax_belief(logits, 1.0), np.full(len(LEAVES), 1 / len(LEAVES)))


def test_prior_for_method_covers_every_method() -> None:
    expected = {
        Method.RANDOM: PriorKind.UNIFORM,
        Method.GREEDY_DOMAIN: PriorKind.DOMAIN,
        Method.PROPHEC_DOMAIN: PriorKind.DOMAIN,
        Method.GREEDY_LANG_SM: PriorKind.SPACY_SM,
        Method.PROPHEC_SM: PriorKind.SPACY_SM,
        Method.GREEDY_LANG_GLOVE: PriorKind.GLOVE,
        Method.PROPHEC_GLOVE: PriorKind.GLOVE,
        Method.GREEDY_LANG_MINILM: PriorKind.MINILM,
        Method.PROPHEC_MINILM: PriorKind.MINILM,
        Method.PROPHEC_PLUS_SM: PriorKind.SPACY_SM,
        Method.PROPHEC_PLUS_GLOVE: PriorKind.GLOVE,
        Method.PROPHEC_PLUS_MINILM: PriorKind.MINILM,
        Method.PROPHEC_PLUS_DOMAIN: PriorKind.DOMAIN,
        Method.PROPHEC_EXP_SM: PriorKind.SPACY_SM,
        Method.PROPHEC_EXP_GLOVE: PriorKind.GLOVE,
        Method.PROPHEC_EXP_MINILM: PriorKind.MINILM,
        Method.PROPHEC_EXP_UNIFORM: PriorKind.UNIFORM,
        Method.PROPHEC_PLUS_EXP_SM: PriorKind.SPACY_SM,
        Method.PROPHEC_PLUS_EXP_GLOVE: PriorKind.GLOVE,
        Method.PROPHEC_PLUS_EXP_MINILM: PriorKind.MINILM,
        Method.PROPHEC_PLUS_EXP_UNIFORM: PriorKind.UNIFORM,
    }
    assert {m: prior_for_method(m) for m in Method} == expected
    assert prior_for_method("prophec_minilm") is PriorKind.MINILM
    with pytest.raises(PriorInputError):
        prior_for_method("teleport")
    # The name says the family: prophec_plus_* are PROPHE-C+, prophec_* PROPHE-C, greedy_* greedy.
    for method, spec in METHODS.items():
        family = "prophec_plus" if method.value.startswith("prophec_plus_") else method.value.split("_")[0]
        assert family == spec.planner.value
    assert methods_with_prior("glove", PlannerFamily.PROPHEC) == (Method.PROPHEC_GLOVE,)
    assert methods_with_prior("glove", PlannerFamily.PROPHEC, experience=True) == (Method.PROPHEC_EXP_GLOVE,)


def test_every_language_kind_is_a_language_model() -> None:
    language = {k.value for k in PriorKind} - {"domain", "uniform"}
    for name in language:
        assert model_class(name).name == name


def test_make_prior_kinds_and_errors() -> None:
    assert make_prior("uniform").kind is PriorKind.UNIFORM
    domain = make_prior(PriorKind.DOMAIN, link_model=link_model())
    assert domain.kind is PriorKind.DOMAIN and isinstance(domain, Prior)
    sm = make_prior("spacy_sm", similarity_scale=5.0)
    assert sm.kind is PriorKind.SPACY_SM and sm.similarity_scale == 5.0  # type: ignore[attr-defined]
    glove = make_prior(PriorKind.GLOVE, negative="absolute")
    assert glove.negative is NegativeCosine.ABSOLUTE  # type: ignore[attr-defined]
    # Language priors of one model share the process-wide embedding cache.
    assert make_prior("glove").embeddings is glove.embeddings  # type: ignore[attr-defined]
    # Context modes: each model's default; a phrase needs a sentence model.
    assert glove.context is ContextMode.WORDS  # type: ignore[attr-defined]
    assert make_prior("minilm").context is model_class("minilm").default_context  # type: ignore[attr-defined]
    assert make_prior("minilm", context="words").context is ContextMode.WORDS  # type: ignore[attr-defined]
    with pytest.raises(PriorInputError, match="sentence model"):
        make_prior("glove", context="phrase")
    with pytest.raises(PriorInputError, match="context"):
        make_prior("minilm", context="paragraph")
    with pytest.raises(PriorInputError, match="kind"):
        make_prior("oracle")
    with pytest.raises(PriorInputError, match="similarity_scale"):
        make_prior("spacy_sm", similarity_scale=float("nan"))


@pytest.mark.parametrize("which", ["language", "domain", "uniform"])
def test_belief_over_leaves_sums_to_one(which: str) -> None:
    graph = build_graph()
    prior: Prior
    if which == "language":
        prior = fake_prior()[0]
    elif which == "domain":
        prior = DomainPrior(link_model())
    else:
        prior = UniformPrior()
    leaves = graph.candidate_leaves()
    for temperature in (0.1, 1.0, 10.0):
        belief = softmax_belief(prior.logits(graph, leaves, "milk"), temperature)
        assert belief.shape == (len(leaves),)
        assert belief.sum() == pytest.approx(1.0)
        assert np.all(belief >= 0)


# -- the context as one phrase ---------------------------------------------------------------------


def test_context_phrase_reads_as_a_sentence() -> None:
    from prophec_planner.embeddings import context_phrase

    assert context_phrase(["desk", "bedroom", "house"]) == "a desk in a bedroom in a house"
    assert context_phrase(["oven", "kitchen", "house"]) == "an oven in a kitchen in a house"
    assert context_phrase(["tv_set", "living_room"]) == "a tv set in a living room"
    with pytest.raises(PriorInputError):
        context_phrase([])
    with pytest.raises(PriorInputError):
        context_phrase(["desk", "_"])


PHRASE_VECTORS = {
    "milk": unit(0),
    "a fridge in a kitchen in a house": unit(30),
    "a sink in a kitchen in a house": unit(70),
    "a bathtub in a bathroom in a house": unit(100),  # negative: floored
    "a sink in a bathroom in a house": unit(80),
    "a kitchen in a house": unit(50),
    "a bathroom in a house": unit(85),
    # "a hall in a house" has no vector
}


def test_phrase_prior_is_one_cosine_per_context() -> None:
    """Slow twin: each leaf's logit from its phrase, computed by hand."""
    encoder = FakeEncoder(PHRASE_VECTORS)
    prior = LanguagePrior(PriorKind.MINILM, EmbeddingModel("fake", encoder), 10.0, context=ContextMode.PHRASE)
    graph = build_graph()
    logits = prior.logits(graph, LEAVES, "milk")
    by_hand = {
        "kitchen0": math.cos(math.radians(50)),
        "bathroom0": math.cos(math.radians(85)),
        "hall0": COSINE_FLOOR,
        "fridge0": math.cos(math.radians(30)),
        "sink0": math.cos(math.radians(70)),
        "bathtub0": COSINE_FLOOR,
        "sink1": math.cos(math.radians(80)),
    }
    np.testing.assert_allclose(logits, [10.0 * by_hand[leaf] for leaf in LEAVES], rtol=1e-12)
    # One embedding per distinct phrase (and the target), then none.
    assert len(encoder.calls) == len(set(encoder.calls)) == 1 + len(LEAVES)
    prior.logits(graph, LEAVES[::-1], "milk")
    assert len(encoder.calls) == 1 + len(LEAVES)
    np.testing.assert_allclose(
        phrase_similarities(graph, ["fridge0"], "milk", prior.embeddings), [math.cos(math.radians(30))]
    )
    with pytest.raises(PriorInputError, match="nowhere"):
        prior.logits(graph, ["nowhere"], "milk")

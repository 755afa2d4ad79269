"""The one table of language models, and the process-wide embedding cache of each.

Adding a model is one entry in ``LANGUAGE_MODELS`` (a class with ``name``, ``__call__(phrase)``,
optionally ``encode_batch``, ``supports_phrase_context`` and ``default_context``) plus its
``PriorKind`` and methods. Every model is refused at first use unless it passes the self-check of
``model_check`` over the household vocabulary (``check_vocabulary``).
"""

from __future__ import annotations

import functools
from typing import Any

from prophec_msgs_py.household_tables import default_link_model

from prophec_planner.embeddings import EmbeddingModel
from prophec_planner.prior_errors import PriorInputError
from prophec_planner.sentence_models import MiniLMModel
from prophec_planner.spacy_models import GloveModel, SpacySmallModel

LANGUAGE_MODELS: dict[str, type[Any]] = {
    "spacy_sm": SpacySmallModel,
    "glove": GloveModel,
    "minilm": MiniLMModel,
}


def model_class(name: str) -> type[Any]:
    try:
        return LANGUAGE_MODELS[name]
    except KeyError:
        raise PriorInputError(f"unknown language model {name!r}; known: {sorted(LANGUAGE_MODELS)}") from None


@functools.cache
def check_vocabulary() -> tuple[str, ...]:
    """The labels the planners ask a model about: the household tables' room, furniture and object
    types and the building label (the data set's vocabulary)."""
    tables = default_link_model()
    return tuple(dict.fromkeys(["house", *tables.room_types, *tables.furniture_types, *tables.object_types]))


@functools.cache
def embedding_model(name: str) -> EmbeddingModel:
    """The process-wide embedding cache of a model (the model loads and is checked on first embed)."""
    return EmbeddingModel(name, model_class(name)(), check_vocabulary())

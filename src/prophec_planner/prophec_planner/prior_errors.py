"""The priors' small exception family, apart from the models so every prior module can raise them."""

from __future__ import annotations


class PriorError(Exception):
    """Base class of the prior modules' errors."""


class PriorInputError(PriorError, ValueError):
    """A prior was given bad input (unknown leaf, empty target, bad parameter); the message names it."""


class PriorUnavailable(PriorError, RuntimeError):
    """A language model needed by a prior cannot be loaded (package or file missing)."""


class ModelCheckFailed(PriorUnavailable):
    """A language model loaded but failed its load-time self-check; the message names the check.

    Why a refusal and not a warning: a damaged embedding table (duplicated rows, related words
    sharing one vector) still yields numbers, and every figure measured with it would be wrong.
    """

"""How fresh a signed message must be: the default windows a receiver checks a timestamp against.

Why a module of its own: every node declares these as parameter defaults (``node_security``) even
with signing off, and importing them must not load the cryptography library (about 10 MiB of every
node's memory) into a node that never signs.
"""

from __future__ import annotations

#: Oldest a message may be when it arrives (s); None turns the check off (see ``TrustStore.reader``).
DEFAULT_MAX_AGE_S = 30.0
#: How far ahead of the receiver's clock a timestamp may be (s): clock skew between hosts.
DEFAULT_MAX_FUTURE_S = 5.0

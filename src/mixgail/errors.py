"""The one exception type for user mistakes.

Anything a user can get wrong (a missing or corrupt file, a shape that does not fit the env,
an unknown name, an invalid config value) raises :class:`MixgailError` with a one-line message
that names the problem. The CLI prints that line and exits non-zero, without a traceback;
library users catch it as a ``ValueError``.
"""

from __future__ import annotations


class MixgailError(ValueError):
    """A user-facing error: the message is one line that names the problem."""

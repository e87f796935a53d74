"""The one exception type a user sees.

Library code raises :class:`InputError` for anything a user can fix (a malformed
file, an impossible parameter, an output that already exists). The command line
prints its message on one line and exits with code 2; nothing else is shown.
"""

from __future__ import annotations


class InputError(ValueError):
    """A problem with user input, reported as one line and exit code 2."""

"""The one exception type for a user's mistake."""

from __future__ import annotations


class ConfigError(ValueError):
    """A bad input from the user: a field, a file, a policy or a method name.

    The message is one line and names what is wrong; the command line prints it and exits
    with status 2. Any other exception is a bug in crnsim.
    """

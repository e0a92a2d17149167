"""The base of every failure a user can act on, whichever package raises it."""
from __future__ import annotations


class UserError(Exception):
    """A failure the user can act on: a bad file or value, a node that died.

    The message is one line that says what and where; the ``furuta``
    command prints it as ``furuta VERB: error: MESSAGE`` with exit code 1.
    Each package raises its own subclass (``RunError``, ``CliError``).
    """

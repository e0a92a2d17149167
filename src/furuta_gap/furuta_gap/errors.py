"""The gap analysis' own exception."""
from __future__ import annotations


class GapError(ValueError):
    """The data or the nominal model cannot be diagnosed; the message is one line."""

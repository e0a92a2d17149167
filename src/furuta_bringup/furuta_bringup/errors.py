"""The bring-up's own error: a run that cannot start or did not finish."""
from __future__ import annotations

from furuta_common.errors import UserError


class RunError(UserError):
    """A run's options, parameter files or processes failed; one line, with where."""

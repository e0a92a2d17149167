"""Progress and warning lines for a person at a terminal, on stderr (stdout stays for data)."""
from __future__ import annotations

import sys


def progress(text: str) -> None:
    """One progress line on stderr (stdout stays clean for ``--json``)."""
    print(text, file=sys.stderr, flush=True)

"""The furuta command: runs, scenarios, recording, analysis and the demo."""

__version__ = "0.1.0"

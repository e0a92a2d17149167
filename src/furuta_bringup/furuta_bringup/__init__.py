"""The furuta command: runs, scenarios, recording, analysis and the demo."""

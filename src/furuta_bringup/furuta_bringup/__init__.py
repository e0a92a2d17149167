"""Runs of the node graph: scenarios, the run engine, in-process runs, validations, the bench."""

__version__ = "0.1.0"

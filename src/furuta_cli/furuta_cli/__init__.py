"""The ``furuta`` command: argparse, one module per verb, output (the work is below it)."""

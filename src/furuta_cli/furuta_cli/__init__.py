"""The ``furuta`` command: argparse, one module per verb, output; the work is in the packages below."""

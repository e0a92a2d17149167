"""The ``furuta`` verbs, one module each: ``add_parser(sub)`` and ``run(args) -> exit code``."""

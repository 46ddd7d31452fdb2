"""Subcommands of the ``spraypath`` console script, one module each (see :mod:`studio.cli`)."""

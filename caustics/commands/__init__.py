"""Subcommands: each module defines ``register(subparsers, parents)`` and a ``run(args)``."""

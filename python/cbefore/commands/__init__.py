"""Subcommands of the ``cbefore`` CLI: one module each, with ``register(subparsers)``.

A module's ``register`` adds its parser and sets ``func`` to a callable taking the parsed
arguments and returning the process exit code (see :mod:`cbefore.cli`).
"""

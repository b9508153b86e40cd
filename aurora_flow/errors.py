"""Errors that mean "the input is wrong", not "the work failed" (the CLI exits 2 for them)."""

from __future__ import annotations


class UsageError(ValueError):
    """A request that cannot be carried out as given (a description no system matches, options
    that contradict each other, a model file that cannot be read); the message says what to give."""

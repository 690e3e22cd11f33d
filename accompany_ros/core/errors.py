"""One base class for user-facing errors.

Anything derived from :class:`AccompanyError` is a user mistake or bad input (a missing
file, a malformed scenario, an invalid parameter, a broken bag): the command line prints
it as one line and exits with code 2. Every other exception is a bug and keeps its
traceback.
"""

from __future__ import annotations


class AccompanyError(Exception):
    """A user-facing error: one line and ``exit_code``."""

    exit_code = 2


class UsageError(AccompanyError):
    """A bad command-line argument."""

"""User-facing errors: the command line prints them without a traceback and exits 2."""

from __future__ import annotations

from collections.abc import Iterable


class UserError(Exception):
    """Bad input from the user (a file, a parameter, an argument); the message says what."""


class ConfigError(UserError):
    """A parameter file is missing a field, or a field has a wrong type or value."""


def shown(names: str | Iterable[str]) -> str:
    """User text for a one-line message: a name as is, or quoted when it holds line breaks.

    An iterable of names is joined with ``", "``.
    """
    if isinstance(names, str):
        return names if names.isprintable() else repr(names)
    return ", ".join(shown(n) for n in names)

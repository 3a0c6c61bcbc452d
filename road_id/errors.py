"""User-facing errors: the command line prints them without a traceback and exits 2."""


class UserError(Exception):
    """Bad input from the user (a file, a parameter, an argument); the message says what."""


class ConfigError(UserError):
    """A parameter file is missing a field, or a field has a wrong type or value."""

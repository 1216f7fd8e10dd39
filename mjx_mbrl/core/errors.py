"""Errors that the command line turns into one-line messages."""


class ConfigError(ValueError):
    """A bad configuration value; the message names the field."""

"""The exception hierarchy of evoctl.

Every error that a user can cause (a bad file, option, configuration or API argument) is an
:class:`EvoctlError`; the CLI turns it into a one-line message and a non-zero exit.
"""


class EvoctlError(Exception):
    """Base class of every error that evoctl raises on purpose."""


class ConfigError(EvoctlError, ValueError):
    """A configuration value, option or API argument is invalid."""


class DataFileError(EvoctlError, ValueError):
    """A data file (csv, mat, json, toml) is missing, malformed or holds impossible values."""


class PlantIOError(EvoctlError, RuntimeError):
    """The plant cannot be read or written (lost link, timeout, malformed frame)."""


__all__ = ["ConfigError", "DataFileError", "EvoctlError", "PlantIOError"]

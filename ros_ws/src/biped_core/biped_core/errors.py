"""Errors the core raises for bad input: each carries a message meant for a user."""


class BipedError(Exception):
    """Base class: a clear, user-facing error (the CLI prints it without a traceback)."""


class ConfigError(BipedError):
    """A parameter or gait-library file is missing, malformed or inconsistent."""


class InputError(BipedError):
    """A state, torque or request has the wrong shape, is not finite, or is out of range."""


class UnknownGaitError(BipedError):
    """A gait name that the library does not hold."""

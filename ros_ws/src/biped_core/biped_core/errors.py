"""Errors the core raises: each carries a message meant for a user. Bad input (the CLI's exit
status 2) and a computation that did not reach its goal (``ComputationError``, status 1)."""


class BipedError(Exception):
    """Base class: a clear, user-facing error (the CLI prints it without a traceback)."""


class ConfigError(BipedError):
    """A parameter or gait-library file is missing, malformed or inconsistent."""


class InputError(BipedError):
    """A state, torque or request has the wrong shape, is not finite, or is out of range."""


class UnknownGaitError(BipedError):
    """A gait name that the library does not hold."""


class ComputationError(BipedError):
    """A computation on valid input did not reach its goal: a design with no feasible
    result, a Newton solve that did not converge. Not the user's input's fault."""

"""Errors raised by the core; each message names the problem and the fix."""


class RetinaError(ValueError):
    """Bad input to a core computation (a malformed file, an impossible parameter)."""

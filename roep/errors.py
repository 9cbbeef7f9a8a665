"""The errors a user can cause: each message is one line naming the value and what is valid.

Command lines catch `UsageError` and print it as `error: ...` with exit code 2, never a traceback.
"""


class UsageError(Exception):
    """Bad input from the user (a setting, a file): the message is one line."""


class ConfigError(UsageError, ValueError):
    """A bad configuration value."""


class CheckpointError(UsageError, RuntimeError):
    """A checkpoint that cannot be read safely, is damaged, or belongs to another configuration."""


def first_line(exc: BaseException) -> str:
    """An exception's message cut to its first line (the name of its type when it has none)."""
    lines = str(exc).strip().splitlines()
    return lines[0].strip() if lines else type(exc).__name__

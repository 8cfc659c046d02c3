"""The project's one error type, so that callers can catch every bad-input error at once, and
how its messages show a bad value."""

from typing import Any


class CollabError(ValueError):
    """Bad input to collab-marl. The message names the parameter, the bad value and the fix."""


def brief(value: Any, limit: int = 60) -> str:
    """``repr(value)`` cut to ``limit`` characters, for an error message about a bad value.

    >>> brief("x" * 100, 10)
    "'xxxxxx..."
    """
    try:
        text = repr(value)
    except ValueError:  # an integer too long for str()
        text = f"<{type(value).__name__} too large to show>"
    return text if len(text) <= limit else text[: limit - 3] + "..."

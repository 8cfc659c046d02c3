"""The project's one error type, so that callers can catch every bad-input error at once."""


class CollabError(ValueError):
    """Bad input to collab-marl. The message names the parameter, the bad value and the fix."""

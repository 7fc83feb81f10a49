"""The one exception type users see: a message naming the problem and the fix."""


class CausticsError(Exception):
    """A user-facing error; the CLI prints it as one line and exits non-zero."""

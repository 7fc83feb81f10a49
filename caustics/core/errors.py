"""The exceptions users see: one line naming the problem and the fix.

The exit status tells bad input from a failure of the run itself:

* :class:`CausticsError` (exit 2): the input is wrong or impossible (an option,
  a size, a corrupt or foreign file, a folder of another kind);
* :class:`RunFailure` (exit 1): the input is fine but the run could not finish
  (disk full, no permission, no OpenGL driver).
"""

from __future__ import annotations


class CausticsError(Exception):
    """A user-facing error about the input; the CLI prints it as one line, exit 2."""

    exit_code = 2


class RunFailure(CausticsError):
    """A user-facing error of the environment, not the input; exit 1."""

    exit_code = 1

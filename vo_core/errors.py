"""User-facing errors.

Every problem a user can cause (missing file, bad calibration, unreadable video, ...)
raises :class:`InputError` with a one-line message naming the problem *and* the fix.
The command-line entry points catch it, print ``error: <message>`` and exit with code 2.
"""


class InputError(Exception):
    """Bad input. ``str(err)`` is a single line: what is wrong, then how to fix it."""

    exit_code = 2

    def __init__(self, problem: str, fix: str | None = None):
        msg = problem if fix is None else f"{problem} — {fix}"
        super().__init__(" ".join(msg.split()))  # always one line

"""User-facing errors.

Every problem a user can cause (missing file, bad calibration, unreadable video, ...) raises
:class:`InputError` with a one-line message naming the problem *and* the fix. It is a library
exception like any other: library code raises it and never exits. Only the commands (``vo-run``,
``vo-eval``, ``vo-train``, the ``python -m`` tools) catch it, print :func:`error_line` and exit with
:data:`EXIT_USER_ERROR`. A programmer's mistake (a wrong array shape passed by code) is a
``ValueError``/``TypeError``, never an InputError: it is not the user's to fix.
"""

from __future__ import annotations

__all__ = ["InputError", "EXIT_USER_ERROR", "error_line"]

#: The exit status of a command whose user erred (argparse's own status for a bad flag).
EXIT_USER_ERROR = 2


class InputError(Exception):
    """Bad input. ``str(err)`` is a single line: what is wrong, then how to fix it."""

    def __init__(self, problem: str, fix: str | None = None):
        msg = problem if fix is None else f"{problem} — {fix}"
        super().__init__(" ".join(msg.split()))  # always one line


def error_line(prog: str, err: BaseException) -> str:
    """The one line every monovo command prints for a user's error: ``<prog>: error: <problem — fix>``.

    A PermissionError no check foresaw (a file inside a data set) is the user's too: still one line.
    """
    if isinstance(err, PermissionError):
        return (f"{prog}: error: permission denied: {err.filename or err} — make it readable (or writable) "
                "for this user, or pass another path")
    return f"{prog}: error: {' '.join(str(err).split())}"

"""Text files of numbers, one record a line (trajectories, calibration matrices): the one line reader.

A record line holds numbers separated by white space or commas; blank lines and ``#`` comments are
skipped. What a file that is not such numbers means (a one-line :class:`~vo_core.errors.InputError`
naming the file, or "not this format, try the next") is the caller's: :class:`NotNumbers` carries
the line number for its message.
"""

from __future__ import annotations

from collections.abc import Iterator

__all__ = ["NotNumbers", "numeric_lines"]


class NotNumbers(ValueError):
    """Line ``line`` (1-based) of a numeric text is not a line of numbers."""

    def __init__(self, line: int):
        super().__init__(f"line {line} is not a line of numbers")
        self.line = line


def numeric_lines(text: str) -> Iterator[tuple[int, list[float]]]:
    """``(line number, numbers)`` of each record line of ``text`` (1-based numbers, for messages);
    raises :class:`NotNumbers` at the first line that is not all numbers."""
    for n, line in enumerate(text.splitlines(), 1):
        line = line.strip()
        if not line or line.startswith("#"):
            continue
        try:
            yield n, [float(x) for x in line.replace(",", " ").split()]
        except ValueError:
            raise NotNumbers(n) from None

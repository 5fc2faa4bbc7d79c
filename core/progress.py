"""The one progress convention: long work tells its steps, one line each, to a callback that may be None.

``rvparc`` passes a callback that prints to standard error; Blender passes one that updates its status
bar; the Python API's default is silence. A callback may stop the work by raising :class:`Cancelled`
(Blender's Esc): core lets it through, and the work has then written nothing.
"""
from __future__ import annotations

from collections.abc import Callable

__all__ = ["Progress", "Cancelled", "teller"]

Progress = Callable[[str], None]
"""A callback that takes one line of progress (no newline)."""


class Cancelled(Exception):  # noqa: N818 (not an error: the user asked the work to stop)
    """Raised by a progress callback to stop long work (the user pressed Esc); not a problem of the input,
    so deliberately not an :class:`~.errors.RVParcellationError` (which core catches to leave a frame out)."""


def _silent(line: str) -> None:
    """Drop the line."""


def teller(progress: Progress | None) -> Progress:
    """The callback to tell progress lines to: ``progress``, or one that drops them."""
    return _silent if progress is None else progress

"""The one progress convention: long work tells its steps, one line each, to a callback that may be None.

``rvparc`` passes a callback that prints to standard error; Blender passes one that updates its status
bar; the Python API's default is silence.
"""
from __future__ import annotations

from collections.abc import Callable

__all__ = ["Progress", "teller"]

Progress = Callable[[str], None]
"""A callback that takes one line of progress (no newline)."""


def _silent(line: str) -> None:
    """Drop the line."""


def teller(progress: Progress | None) -> Progress:
    """The callback to tell progress lines to: ``progress``, or one that drops them."""
    return _silent if progress is None else progress

"""The project's error types: one base class for every problem the user can fix.

Every error that core raises for bad input (a file, a surface, landmarks, frames, options, an output
folder) is a :class:`RVParcellationError`. The command line and the Blender operators catch this type
(and ``OSError`` for files) and show its message as one line; any other exception is a bug in
rv-parcellation and is reported as one, with its traceback.

The base class derives from ``ValueError`` so that code written against earlier releases, which caught
``ValueError``, keeps working. This module imports nothing of the project's, so every module can use it.
"""
from __future__ import annotations

__all__ = [
    "RVParcellationError", "MeshFileError", "SurfaceError", "LandmarkError", "FrameError", "MeshingError",
    "OutputError", "OptionError", "quoted", "counted", "listed", "listed_points",
]

QUOTE_CHARS = 100
"""At most this many characters of a bad line, value or key are quoted in an error message."""


class RVParcellationError(ValueError):
    """A problem with the user's input or options; its message says what is wrong and what to do."""


class MeshFileError(RVParcellationError):
    """A mesh file that cannot be read; the message names the file, where it stops and what to do."""

    def __init__(self, source: str, message: str):
        self.source = source
        super().__init__(f"{source}: {message}")

    def __reduce__(self):  # picklable (worker processes send errors back)
        return (type(self), (self.source, str(self)[len(self.source) + 2:]))


class SurfaceError(RVParcellationError):
    """The input surface cannot be used as it is and cannot be repaired safely."""


class LandmarkError(RVParcellationError):
    """Landmarks are missing, malformed or do not fit the mesh."""


class FrameError(RVParcellationError):
    """Frames of a sequence do not fit together, or an ED/ES frame or time does not exist."""


class MeshingError(RVParcellationError):
    """The volume mesh could not be made, or does not fill the surface (a safety check after the fact)."""


class OutputError(RVParcellationError):
    """The output folder cannot hold the results (it exists with results, or cannot be written)."""


class OptionError(RVParcellationError):
    """An option or argument has a value that makes no sense."""


def quoted(text, limit: int = QUOTE_CHARS) -> str:
    """``repr`` of ``text``, cut to at most about ``limit`` characters (after escaping), for a message."""
    text = str(text)
    shown = repr(text)
    if len(shown) <= limit + 2:
        return shown
    return shown[:limit] + f"... ({len(text):,} characters)"


def counted(count: int, singular: str, plural: str) -> str:
    """'1 face', '3 faces'."""
    return f"{count} {singular if count == 1 else plural}"


def listed(items, show: int = 3) -> str:
    """The first few of some indices or names, '4, 7, 9, ...'."""
    shown = ", ".join(str(i.item() if hasattr(i, "item") else i) for i in list(items[:show]))
    return shown + (", ..." if len(items) > show else "")


def listed_points(points_mm, show: int = 3) -> str:
    """The first few of some points, '(1.0, 2.0, 3.0), (...), ... mm'."""
    shown = ", ".join("(" + ", ".join(f"{round(float(c), 1) + 0.0:.1f}" for c in p) + ")" for p in points_mm[:show])
    return shown + (", ..." if len(points_mm) > show else "") + " mm"

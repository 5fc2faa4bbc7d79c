"""How every operator runs core work: user errors reported as errors, bugs as bugs, progress shown.

:func:`run_reported` wraps an operator's work: a :class:`RVParcellationError` (the input or options; the
user can fix it) or an ``OSError`` (a file) is reported as one ERROR line; missing wheels as the
dependency message; anything else as an internal error with the traceback printed to the system console.
:func:`report_lines` reports core's report lines ('warning: ...' as warnings), :func:`progress` wraps
``window_manager.progress_begin/update/end``, :func:`ui` formats a translatable UI string and
:func:`poll_active_mesh` is the operators' common poll.
"""
from __future__ import annotations

import contextlib
import traceback

import bpy

DEPENDENCIES_MISSING = ("rv_parcellation cannot load its dependencies ({error}): install the extension from its "
                        "built zip, which carries the scipy, pygeodesic and pytetwild wheels")
INTERNAL_ERROR = ("internal error (a bug in rv-parcellation; please report it): {kind}: {error} "
                  "(traceback in the system console)")


def ui(text: str, **values) -> str:
    """``text`` translated into the interface language, then ``{name}`` fields filled from ``values``."""
    return bpy.app.translations.pgettext_iface(text).format(**values)


WHEELS = ("scipy", "pygeodesic", "pytetwild")
"""The packages the extension's zip carries as wheels (an ImportError naming another one is a bug)."""


def report_bug(operator, error: BaseException) -> None:
    """Report ``error`` as a bug in rv-parcellation on ``operator``, its traceback in the system console."""
    traceback.print_exception(error)
    operator.report({"ERROR"}, INTERNAL_ERROR.format(kind=type(error).__name__, error=error))


def run_reported(operator, work) -> set[str]:
    """Call ``work()`` under the preferences' size policy; {'FINISHED'}, or {'CANCELLED'} with the error
    reported on ``operator`` (:func:`report_error`).

    ``work`` reports its own success; it must leave Blender's data unchanged when it raises (do the core
    work first, write to Blender last).
    """
    try:
        with size_policy_of_preferences():
            work()
    except Exception as error:  # classified and reported: see report_error  # noqa: BLE001
        report_error(operator, error)
        return {"CANCELLED"}
    return {"FINISHED"}


def size_policy_of_preferences():
    """core's size policy as the add-on's preferences set it (enter it with ``with``); read Blender's
    preferences on the calling (main) thread, so the policy can be entered on a worker thread."""
    from ..core.mesh.cost import size_policy
    from .preferences import HOW_TO_ALLOW, allow_large

    return size_policy(allow_large(), how_to_allow=HOW_TO_ALLOW)


def report_error(operator, error: Exception) -> None:
    """Report ``error`` on ``operator``: a :class:`RVParcellationError` (the input or options; the user can
    fix it) or an ``OSError`` (a file) as one ERROR line; a missing wheel as the dependency message;
    anything else as a bug, its traceback in the system console."""
    from ..core.errors import RVParcellationError

    if isinstance(error, ImportError) and (error.name or "").partition(".")[0] in WHEELS:
        operator.report({"ERROR"}, DEPENDENCIES_MISSING.format(error=error))  # a wheel the zip carries is missing
    elif isinstance(error, (RVParcellationError, OSError)):
        operator.report({"ERROR"}, str(error))
    else:  # a bug in rv-parcellation (our own import failing included): say so, keep the traceback
        report_bug(operator, error)


def report_lines(operator, lines, prefix: str = "") -> None:
    """Report core's report lines: 'warning: ...' lines as WARNING (without their 'warning: ', which Blender
    shows itself as 'Warning:'), the others as INFO."""
    for line in lines:
        if line.startswith("warning:"):
            operator.report({"WARNING"}, prefix + line.removeprefix("warning:").lstrip())
        else:
            operator.report({"INFO"}, prefix + line)


@contextlib.contextmanager
def progress(context, steps: int):
    """``with progress(context, n) as step:`` call ``step(k)`` after each of ``n`` steps (cursor progress)."""
    window_manager = context.window_manager
    window_manager.progress_begin(0, max(steps, 1))
    try:
        yield window_manager.progress_update
    finally:
        window_manager.progress_end()



REGION_OBJECT_KEY, SOURCE_OBJECT_KEY = "rv_region", "rv_parcellation_source"
"""The custom properties Parcellate puts on its region objects (:mod:`.results`: the same names)."""
MAP_LINES_KEY = "rv_map_lines_of"
"""The custom property Distance Maps puts on its lines object (:mod:`.surface_tools`): the surface's name."""


def poll_active_mesh(cls, context, mode: str | None = "OBJECT") -> bool:
    """An operator's poll: the active object is a mesh (in ``mode``, unless None); else say what to do.

    Parameters
    ----------
    cls : type
        The operator class (its ``poll_message_set`` shows the reason in the UI).
    context : bpy.types.Context
    mode : 'OBJECT', 'EDIT' or None
        The mode the operator needs; None: any.
    """
    obj = context.active_object
    if obj is None or obj.type != "MESH":
        cls.poll_message_set("Make the right-ventricle surface mesh the active object")
        return False
    if obj.get(MAP_LINES_KEY) is not None:  # the lines Distance Maps drew over a surface
        cls.poll_message_set(f"These are the map lines of '{obj.get(MAP_LINES_KEY)}': make that surface the active "
                             "object")
        return False
    if obj.get(REGION_OBJECT_KEY) is not None:  # a region Parcellate made, not a surface to work on
        cls.poll_message_set(f"This is a region of '{obj.get(SOURCE_OBJECT_KEY, 'a parcellation')}': make its "
                             "source surface the active object")
        return False
    if mode is not None and obj.mode != mode:
        cls.poll_message_set("Switch to Edit Mode and select the vertices first" if mode == "EDIT"
                             else "Switch to Object Mode first")
        return False
    return True

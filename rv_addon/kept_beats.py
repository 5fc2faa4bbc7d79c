"""The last measured beat of each object, kept for this session, so that Export Report writes ``rvparc cycle``'s
files (figures included) after Parcellate Cycle.

A saved .blend keeps the cycle's table (``Object.rv_cycle``) but not the parcellation it came from (the ED
distances and volume meshes the region pictures are drawn from). After a reload, or once the object's mesh,
beat or stored cycle no longer match, nothing is kept and the report writes the stored table instead.
"""
from __future__ import annotations

KEPT: dict[str, tuple[tuple, object]] = {}
"""Object name -> (:func:`signature` when kept, the core ``MeasuredBeat``); the newest last."""
MOST = 4
"""At most this many objects' beats are kept (each holds its volume meshes: a few to tens of MB)."""


def signature(obj) -> tuple:
    """What must not have changed since the beat was kept: vertex count, beat frames, the stored volumes."""
    return (len(obj.data.vertices), len(obj.rv_beat.frames), tuple(f"{f.total_ml:.4f}" for f in obj.rv_cycle.frames))


def keep(obj, measured) -> None:
    """Keep ``measured`` (core's MeasuredBeat) for ``obj``, after its cycle was stored on it."""
    KEPT.pop(obj.name, None)
    KEPT[obj.name] = (signature(obj), measured)
    while len(KEPT) > MOST:
        KEPT.pop(next(iter(KEPT)))


def kept(obj):
    """The MeasuredBeat kept for ``obj`` if it still matches the object, else None."""
    entry = KEPT.get(obj.name)
    return entry[1] if entry is not None and entry[0] == signature(obj) else None

"""Beats as Blender objects for the cycle and strain tests (until the importer makes them): one mesh whose
frames are shape keys, ``rv_beat`` filled, landmark vertex groups; and a recorder that replays fTetWild's
volume meshes (fTetWild is not deterministic between runs)."""
from __future__ import annotations

import importlib

import numpy as np

from support.blender import DEV_MODULE, landmark_groups, make_active, mesh_object


def key_name(k: int) -> str:
    return f"frame {k:02d}"


def beat_object(bpy, name, frames_mm, faces, sets, times_ms=None, ed=0, es=-1, first_scene_frame=1, spacing=5):
    """A mesh object holding ``frames_mm`` (F, n, 3) as shape keys 'frame 00' (the basis), 'frame 01', ...

    ``rv_beat`` lists them with their times (NaN without), scene frames ``first_scene_frame + k * spacing``
    and the ED / ES marks; the landmark sets become the rv_* vertex groups. The object is made active.
    """
    shape_keys = importlib.import_module(f"{DEV_MODULE}.rv_addon.shape_keys")
    obj = mesh_object(bpy, name, frames_mm[0], faces, landmark_groups(sets))
    obj.shape_key_add(name=key_name(0), from_mix=False)
    for k, frame in enumerate(frames_mm[1:], start=1):
        shape_keys.set_key_vertices(obj, key_name(k), frame)
    for k in range(len(frames_mm)):
        item = obj.rv_beat.frames.add()
        item.key_name, item.scene_frame = key_name(k), first_scene_frame + k * spacing
        item.time_ms = float("nan") if times_ms is None else float(times_ms[k])
        item.source = f"{name} frame {k}"
    obj.rv_beat.ed, obj.rv_beat.es = ed, es
    make_active(bpy, obj)
    return obj


class VolumeMeshReplay:
    """Record the volume meshes the extension's core makes, then hand the same ones, in order, to the
    pip-installed core (patch both modules' ``tetrahedralise`` with :meth:`install`)."""

    def __init__(self, monkeypatch):
        self.made, self.replayed = [], 0
        for module in ("parcellation.single_frame", "parcellation.cycle"):  # one frame meshes, and a beat
            extension = importlib.import_module(f"{DEV_MODULE}.core.{module}")
            reference = importlib.import_module(f"rv_parcellation.core.{module}")
            real = extension.tetrahedralise
            monkeypatch.setattr(extension, "tetrahedralise", lambda *args, real=real, **kwargs:
                                self.made.append(real(*args, **kwargs)) or self.made[-1])
            monkeypatch.setattr(reference, "tetrahedralise", self._replay)

    def _replay(self, *args, **kwargs):
        from rv_parcellation.core.parcellation.tetrahedralise import VolumeMesh

        mesh = self.made[self.replayed]
        self.replayed += 1
        return VolumeMesh(mesh.points_mm.copy(), mesh.tets.copy())  # a copy that shares no cache


def as_blender_floats(vertices_mm) -> np.ndarray:
    """Coordinates as a Blender mesh holds them (single precision)."""
    return np.asarray(vertices_mm, dtype=np.float32).astype(np.float64)


def reference_landmarks(obj):
    """The object's landmark vertex groups as the pip-installed core's Landmarks (not the extension's class)."""
    from rv_parcellation.core.landmarks import Landmarks

    groups = importlib.import_module(f"{DEV_MODULE}.rv_addon.mesh_bridge").landmarks_from_vertex_groups(obj)
    return Landmarks(groups.apex, groups.tricuspid, groups.pulmonary)

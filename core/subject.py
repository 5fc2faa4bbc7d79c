"""From files on disk to what the method needs: a repaired ED surface, its ES frame and landmarks.

Each choice made on the user's behalf (repairs, which frames are ED and ES, where the landmarks came
from) is recorded in plain words in ``report``.
"""
from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from .ejection import pick_ed_es
from .io import read_mesh, read_tomtec_zip
from .landmarks import (LandmarkError, Landmarks, available_presets, detect_landmarks, landmarks_preset,
                        preset_valve_faces, presets_for_topology, read_landmarks_json, remap_landmarks,
                        validate_landmarks)
from .repair import carry_frame_mm, check_frame_correspondence, repair_surface
from .volume import enclosed_volume_ml

TOMTEC_PRESET = "tomtec_rv_938"


@dataclass(frozen=True)
class Subject:
    """One beat ready to parcellate: ED (and optionally ES) vertices (mm) on shared faces.

    valve_faces: faces that are valve, not myocardium (caps added by the repair, or marked by a preset).
    """

    name: str
    ed_vertices_mm: np.ndarray
    es_vertices_mm: np.ndarray | None
    faces: np.ndarray
    valve_faces: np.ndarray
    landmarks: Landmarks
    ed_time_ms: float | None = None
    es_time_ms: float | None = None
    report: list[str] = field(default_factory=list)


def _is_tomtec_zip(path: Path) -> bool:
    return path.name.lower().endswith(".zip")


def _read_frames(mesh: Path, es_mesh: Path | None, report: list[str]):
    """(ED vertices, ES vertices or None, faces, ED time, ES time) from one file or an ED/ES pair."""
    if _is_tomtec_zip(mesh):
        if es_mesh is not None:
            raise ValueError(f"{mesh.name} holds the whole sequence: give it alone, without a second mesh")
        seq = read_tomtec_zip(mesh)
        ed, es = seq.ed_index, seq.es_index
        if ed is None or es is None:
            volumes = [enclosed_volume_ml(f, seq.faces) for f in seq.frames_mm]
            ed, es = pick_ed_es(volumes)
            report.append(f"the header names no ED/ES times: ED = frame {ed} (largest volume), "
                          f"ES = frame {es} (smallest volume)")
        else:
            report.append(f"ED = frame {ed} ({seq.times_ms[ed]:g} ms), ES = frame {es} ({seq.times_ms[es]:g} ms), "
                          f"from the header of {mesh.name}")
        return seq.frames_mm[ed], seq.frames_mm[es], seq.faces, float(seq.times_ms[ed]), float(seq.times_ms[es])
    ed_data = read_mesh(mesh)
    es_vertices = None
    if es_mesh is not None:
        es_data = read_mesh(es_mesh)
        es_vertices = check_frame_correspondence(len(ed_data.vertices_mm), es_data.vertices_mm, f"ES frame {es_mesh.name}")
        if not np.array_equal(es_data.faces, ed_data.faces):
            raise ValueError(f"{es_mesh.name} has other faces than {mesh.name}: ED and ES must be the same mesh "
                             "tracked over the beat (vertex correspondence)")
    return ed_data.vertices_mm, es_vertices, ed_data.faces, None, None


def _choose_landmarks(spec: str | None, surface, input_vertices_mm: np.ndarray, n_input_faces: int,
                      report: list[str]):
    """(Landmarks on the repaired surface, preset name or None) from a JSON file, a preset name, or
    'auto' (None = auto)."""
    n_input = len(input_vertices_mm)
    spec = spec or "auto"
    if spec == "auto":
        if len(surface.holes) == 2:
            detected = detect_landmarks(surface.vertices_mm, surface.faces, surface.holes)
            report.extend(detected.report)
            return detected.landmarks, None
        matching = presets_for_topology(n_input, n_input_faces)
        if len(matching) != 1:
            raise LandmarkError(
                f"cannot choose landmarks automatically: the surface had {len(surface.holes)} open valve "
                f"holes (automatic detection needs 2) and its {n_input} vertices and {n_input_faces} faces "
                f"match {len(matching)} presets; give --landmarks FILE.json with 'apex', 'tricuspid' and "
                "'pulmonary' vertex indices")
        spec = matching[0]
        report.append(f"the surface has {n_input} vertices and {n_input_faces} faces, the topology of preset {spec}")
    if spec == "tomtec":
        spec = TOMTEC_PRESET
    preset = spec if spec in available_presets() else None
    if preset:
        landmarks = landmarks_preset(spec, n_vertices=n_input)
        report.append(f"landmarks: preset {spec}")
    elif Path(spec).suffix.lower() == ".json":
        loaded = read_landmarks_json(spec, vertices_mm=input_vertices_mm, n_vertices=n_input)
        landmarks = loaded.landmarks
        report.extend(loaded.report)
        report.append(f"landmarks: {Path(spec).name}")
    else:
        raise LandmarkError(f"--landmarks {spec!r} is neither a .json file, 'auto', 'tomtec' nor a preset "
                            f"({', '.join(available_presets())})")
    landmarks = remap_landmarks(landmarks, surface.vertex_map)
    validate_landmarks(landmarks, len(surface.vertices_mm))
    return landmarks, preset


def _valve_faces(surface, preset: str | None, n_input_faces: int) -> np.ndarray:
    """Cap faces added by the repair, and the faces a preset marks as valves (carried by face_map)."""
    valve = surface.valve_faces.copy()
    marked = preset_valve_faces(preset, n_input_faces) if preset else None
    if marked is not None:
        kept = surface.face_map[marked]
        valve[kept[kept >= 0]] = True
    return valve


def load_subject(mesh, es_mesh=None, landmarks: str | None = None) -> Subject:
    """Read a surface (or a TomTec zip, or an ED/ES pair), repair it and find its landmarks.

    ``landmarks``: a JSON file, 'auto' (two open valve holes → detected; a mesh with the topology of
    a preset, e.g. the 938-vertex TomTec one → that preset), 'tomtec', or a preset name.
    """
    mesh = Path(mesh)
    es_mesh = Path(es_mesh) if es_mesh is not None else None
    for path in (mesh, es_mesh):
        if path is not None and not path.is_file():
            raise FileNotFoundError(f"{path} does not exist (or is not a file): check the path")
    report: list[str] = []
    ed, es, faces, ed_time, es_time = _read_frames(mesh, es_mesh, report)
    surface = repair_surface(ed, faces)
    report.extend(surface.report)
    chosen, preset = _choose_landmarks(landmarks, surface, ed, len(faces), report)
    es_vertices = carry_frame_mm(surface, es, "ES frame") if es is not None else None
    name = mesh.name.split(".")[0]
    return Subject(name, surface.vertices_mm, es_vertices, surface.faces, _valve_faces(surface, preset, len(faces)),
                   chosen, ed_time, es_time, report)

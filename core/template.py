"""The template ("registration") partition (paper §2.5, METHOD.md §11): the alternative the paper compares with.

A template is the mean shape of surfaces in vertex correspondence by generalised Procrustes analysis
(rotation, translation and scale, iterated until the mean settles), parcellated once: its surface
distances d_t, d_p, d_a are computed on it. A subject of the same topology is then parcellated with the
template's distances carried by vertex correspondence (the subject's own tetrahedra are clipped exactly
on the carried fields) instead of its own geodesics. Subjects of another topology need a registration
first (the paper used Deformetrica); that is not built.
"""
from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import numpy as np

from .errors import FrameError, SurfaceError
from .geodesics import SurfaceDistances, landmark_distances
from .landmarks import Landmarks
from .parcellation import Parcellation, parcellate
from .shape_difference import best_fit_transform

__all__ = ["Template", "similarity_align", "generalised_procrustes", "build_template", "template_partition",
           "write_template", "read_template_distances", "TEMPLATE_FIELDS"]

TEMPLATE_FIELDS = ("d_t_mm", "d_p_mm", "d_a_mm")
"""The point-data arrays of a template file: its surface distances (mm)."""


@dataclass(frozen=True)
class Template:
    """A mean shape (n, 3) mm on shared faces (m, 3), its landmarks and surface distances (mm)."""

    vertices_mm: np.ndarray
    faces: np.ndarray
    landmarks: Landmarks
    distances: SurfaceDistances
    iterations: int


def similarity_align(source: np.ndarray, target: np.ndarray) -> np.ndarray:
    """``source`` (n, 3) moved by the rotation, scale and translation that best fit it to ``target`` (Umeyama)."""
    scale, rotation, c_source, c_target = best_fit_transform(source, target, True)
    return scale * (source - c_source) @ rotation + c_target


def generalised_procrustes(shapes_mm: np.ndarray, tolerance: float = 1e-12,
                           max_iterations: int = 200) -> tuple[np.ndarray, int]:
    """The mean of shapes (K, n, 3) in correspondence, up to similarity, in the pose and size of the first.

    Each shape is aligned (rotation, translation, scale) to the current mean, the mean is recomputed and
    brought back to the first shape's pose and size, until it moves by less than ``tolerance`` of its
    size.

    Returns
    -------
    (mean (n, 3) float64, iterations)
    """
    shapes = np.asarray(shapes_mm, dtype=np.float64)
    if shapes.ndim != 3 or shapes.shape[2] != 3 or len(shapes) < 1:
        raise FrameError(f"shapes of shape {shapes.shape}: give (K, n, 3) surfaces in vertex correspondence")
    first = shapes[0]
    size = np.linalg.norm(first - first.mean(axis=0))
    mean, iterations, moved = first.copy(), 0, np.inf
    while iterations < max_iterations and moved > tolerance:
        iterations += 1
        aligned = np.stack([similarity_align(s, mean) for s in shapes])
        new = similarity_align(aligned.mean(axis=0), first)
        moved = np.linalg.norm(new - mean) / size
        mean = new
    return mean, iterations


def build_template(shapes_mm: np.ndarray, faces: np.ndarray, landmarks: Landmarks) -> Template:
    """The template of surfaces in correspondence: their Procrustes mean and its surface distances."""
    mean, iterations = generalised_procrustes(shapes_mm)
    return Template(mean, np.asarray(faces, dtype=np.int64), landmarks, landmark_distances(mean, faces, landmarks),
                    iterations)


def template_partition(vertices_mm: np.ndarray, faces: np.ndarray, distances: SurfaceDistances,
                       **parcellate_options) -> Parcellation:
    """Parcellate a subject with a template's distances carried by vertex correspondence.

    Raises
    ------
    SurfaceError
        The subject does not have the template's topology.
    """
    if len(distances.apex_mm) != len(vertices_mm):
        raise SurfaceError(f"the template has {len(distances.apex_mm)} vertices, the subject {len(vertices_mm)}: the "
                           "template partition needs the same topology (a registration to the template is not built)")
    return parcellate(vertices_mm, faces, distances=distances, **parcellate_options)


def write_template(path, template: Template) -> None:
    """The template as a VTK surface with its distances as point data (:data:`TEMPLATE_FIELDS`)."""
    from .io import write_vtk_polydata

    d = template.distances
    write_vtk_polydata(path, template.vertices_mm, template.faces,
                       point_data=dict(zip(TEMPLATE_FIELDS, (d.tricuspid_mm, d.pulmonary_mm, d.apex_mm))))


def read_template_distances(path) -> SurfaceDistances:
    """The surface distances of a template file written by :func:`write_template` (``rvparc template``).

    Raises
    ------
    SurfaceError
        A file without the template's point data.
    """
    from .io import read_mesh

    mesh = read_mesh(path)
    missing = [name for name in TEMPLATE_FIELDS if name not in mesh.point_data]
    if missing:
        raise SurfaceError(f"{Path(path).name} is not a template: it has no {', '.join(missing)} point data (make one "
                           "with rvparc template)")
    t, p, a = (np.asarray(mesh.point_data[name], dtype=np.float64).ravel() for name in TEMPLATE_FIELDS)
    return SurfaceDistances(tricuspid_mm=t, pulmonary_mm=p, apex_mm=a)

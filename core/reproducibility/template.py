"""The template ("registration") partition (paper §2.5, METHOD.md §11): the alternative the paper compares with.

A template is the mean shape of surfaces in vertex correspondence by generalised Procrustes analysis
(rotation, translation and scale, iterated until the mean settles), parcellated once: its surface
distances d_t, d_p, d_a are computed on it. A subject of the same topology is then parcellated with the
template's distances carried by vertex correspondence (the subject's own tetrahedra are clipped exactly
on the carried fields) instead of its own geodesics.

A subject of another topology (another segmentation, a remeshing) is registered to the template first:
a similarity (rotation, translation, scale) from its apex and valve centres and its volume centroid to
the template's, refined by iterative closest points (each subject vertex to its exact closest point on
the template surface, Umeyama's fit, until the fit settles). The template's distances are then read at
each registered vertex's closest point (barycentric) and divided by the scale, so they are in the
subject's millimetres. The paper registered with Deformetrica (a diffeomorphic registration); a
similarity followed by closest points is the simpler, rigid-plus-scale alternative the issue names, and
it is exact for a subject that is a moved and scaled copy of the template.
"""
from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import numpy as np

from ..errors import FrameError, LandmarkError, SurfaceError
from ..landmarks import Landmarks
from ..mesh.closest_points import SurfaceSearch
from ..mesh.volume import enclosed_volume_ml, volume_centroid_mm
from ..parcellation.geodesics import SurfaceDistances, landmark_distances
from ..parcellation.single_frame import Parcellation, parcellate
from .shape_difference import best_fit_transform, landmark_points

__all__ = ["Template", "TemplateSurface", "Registration", "similarity_align", "generalised_procrustes",
           "build_template", "register_to_template",
           "check_template_distances", "check_orientations", "template_partition", "write_template",
           "read_template", "read_template_distances", "TEMPLATE_FIELDS"]

TEMPLATE_FIELDS = ("d_t_mm", "d_p_mm", "d_a_mm")
"""The point-data arrays of a template file: its surface distances (mm)."""
ICP_ITERATIONS = 50
"""At most this many closest-point refinements of a registration."""
ICP_TOLERANCE = 1e-6
"""A registration has settled when its mean closest-point distance changes by less than this times the
subject's size (root mean square distance of its vertices from their centroid)."""


@dataclass(frozen=True)
class Template:
    """A mean shape (n, 3) mm on shared faces (m, 3), its landmarks and surface distances (mm)."""

    vertices_mm: np.ndarray
    faces: np.ndarray
    landmarks: Landmarks
    distances: SurfaceDistances
    iterations: int


@dataclass(frozen=True)
class TemplateSurface:
    """A template as its file holds it (:func:`read_template`).

    Attributes
    ----------
    vertices_mm : (n, 3) float64 array
        The mean shape (mm).
    faces : (m, 3) int64 array
        Its triangles.
    distances : SurfaceDistances
        d_t, d_p, d_a on it (mm); each is 0 on its landmark set.
    """

    vertices_mm: np.ndarray
    faces: np.ndarray
    distances: SurfaceDistances

    def landmark_points(self) -> np.ndarray:
        """(3, 3) the apex, tricuspid and pulmonary centroids: the vertices where each distance is 0 (mm)."""
        columns = {"apex": self.distances.apex_mm, "tricuspid": self.distances.tricuspid_mm,
                   "pulmonary": self.distances.pulmonary_mm}
        return np.stack([self.vertices_mm[np.abs(d) <= 1e-9].mean(axis=0) for d in columns.values()])


@dataclass(frozen=True)
class Registration:
    """A subject registered to a template by a similarity, and the template's distances carried to it.

    Attributes
    ----------
    scale : float
        The subject's size in the template's frame over its own (dimensionless).
    rotation : (3, 3) float64 array
    subject_centre_mm, template_centre_mm : (3,) float64 arrays
        The similarity x -> scale (x − subject_centre) @ rotation + template_centre (mm).
    distances : SurfaceDistances
        The template's d_t, d_p, d_a at each subject vertex, in the subject's mm.
    mean_distance_mm, max_distance_mm : float
        Subject vertices to the template surface after the registration, in the subject's mm.
    iterations : int
        Closest-point refinements made.
    """

    scale: float
    rotation: np.ndarray
    subject_centre_mm: np.ndarray
    template_centre_mm: np.ndarray
    distances: SurfaceDistances
    mean_distance_mm: float
    max_distance_mm: float
    iterations: int

    def moved(self, vertices_mm: np.ndarray) -> np.ndarray:
        """Points (k, 3) of the subject in the template's frame (mm)."""
        return self.scale * (np.asarray(vertices_mm, dtype=np.float64) - self.subject_centre_mm) @ self.rotation \
            + self.template_centre_mm


def check_template_distances(distances: SurfaceDistances, source: str = "the template") -> None:
    """LandmarkError unless each of d_t, d_p, d_a is finite, at least 0 and 0 somewhere (on its landmark).

    A field that is nowhere 0 has lost its landmark (an edited or foreign file): the regions it would give
    are not the method's.
    """
    for name, d in zip(TEMPLATE_FIELDS, (distances.tricuspid_mm, distances.pulmonary_mm, distances.apex_mm)):
        d = np.asarray(d, dtype=np.float64)
        if not np.all(np.isfinite(d)) or d.size == 0 or d.min() < -1e-9:
            raise LandmarkError(f"{source}'s {name} has values that are not distances (not finite or below 0): make "
                                "the template with rvparc template")
        if not np.any(np.abs(d) <= 1e-9):
            raise LandmarkError(f"{source}'s {name} is nowhere 0, so its landmark is unknown (the smallest value is "
                                f"{d.min():.3g} mm): make the template with rvparc template")


def check_orientations(shapes_mm: np.ndarray, faces: np.ndarray) -> None:
    """FrameError unless every shape encloses a positive volume with the shared faces (none mirrored).

    A mirror image cannot be brought onto the others by a rotation, so a Procrustes mean with it is a
    flattened average of two chiralities, not a shape of the cohort.
    """
    volumes = np.array([enclosed_volume_ml(s, faces) for s in shapes_mm])
    bad = np.flatnonzero(~(volumes > 0))
    if bad.size:
        raise FrameError(f"surface {int(bad[0])} encloses {volumes[bad[0]]:.3g} ml with the shared faces: it is "
                         "mirrored or turned inside out against the first; a template needs surfaces of one "
                         "chirality (remove it or mirror it back)")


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
    """The template of surfaces in correspondence: their Procrustes mean and its surface distances.

    Raises
    ------
    FrameError
        A surface mirrored against the others (:func:`check_orientations`).
    """
    check_orientations(np.asarray(shapes_mm, dtype=np.float64), np.asarray(faces, dtype=np.int64))
    mean, iterations = generalised_procrustes(shapes_mm)
    return Template(mean, np.asarray(faces, dtype=np.int64), landmarks, landmark_distances(mean, faces, landmarks),
                    iterations)


def register_to_template(vertices_mm: np.ndarray, faces: np.ndarray, landmarks: Landmarks,
                         template: TemplateSurface, max_iterations: int = ICP_ITERATIONS) -> Registration:
    """Register a subject of any topology to a template (module docstring) and carry its distances.

    Parameters
    ----------
    vertices_mm : (n, 3) float array
        The subject's closed, outward surface (mm).
    faces : (m, 3) int array
        Its triangles.
    landmarks : Landmarks
        The subject's apex and valve sets (the first guess of the similarity).
    template : TemplateSurface
        The template.
    max_iterations : int
        At most this many closest-point refinements.

    Returns
    -------
    Registration

    Raises
    ------
    LandmarkError
        A template whose distances have no zero (not written by ``rvparc template``).
    """
    v = np.asarray(vertices_mm, dtype=np.float64)
    check_template_distances(template.distances)
    source = np.vstack([landmark_points(v, landmarks), volume_centroid_mm(v, faces)])
    target = np.vstack([template.landmark_points(), volume_centroid_mm(template.vertices_mm, template.faces)])
    scale, rotation, c_source, c_target = best_fit_transform(source, target, True)
    size = float(np.sqrt(((v - v.mean(axis=0)) ** 2).sum(axis=1).mean()))
    search = SurfaceSearch(template.vertices_mm, template.faces)
    previous, iterations = np.inf, 0
    while iterations < max_iterations:
        nearest = search.closest(scale * (v - c_source) @ rotation + c_target)
        mean = float(nearest.distance_mm.mean()) / scale
        if previous - mean < ICP_TOLERANCE * size:
            break
        previous, iterations = mean, iterations + 1
        scale, rotation, c_source, c_target = best_fit_transform(v, search.points(nearest), True)
    nearest = search.closest(scale * (v - c_source) @ rotation + c_target)
    corner_values = template.distances.as_columns()[template.faces[nearest.face]]  # (n, 3 corners, 3 fields)
    carried = np.einsum("qj,qjc->qc", nearest.barycentric, corner_values) / scale
    return Registration(scale, rotation, c_source, c_target, SurfaceDistances(*carried.T.copy()),
                        float(nearest.distance_mm.mean()) / scale, float(nearest.distance_mm.max()) / scale,
                        iterations)


def template_partition(vertices_mm: np.ndarray, faces: np.ndarray, template: SurfaceDistances | TemplateSurface,
                       landmarks: Landmarks | None = None, **parcellate_options) -> Parcellation:
    """Parcellate a subject with a template's distances: by vertex correspondence, or by registration.

    Parameters
    ----------
    vertices_mm : (n, 3) float array
        The subject (mm).
    faces : (m, 3) int array
        Its triangles.
    template : SurfaceDistances or TemplateSurface
        The template's distances (then the subject must share its topology), or the template surface: a
        subject with the template's faces takes its distances by correspondence, any other is registered
        (:func:`register_to_template`).
    landmarks : Landmarks, optional
        The subject's landmarks, needed for a registration.
    **parcellate_options
        Passed to :func:`.single_frame.parcellate`.

    Raises
    ------
    SurfaceError
        The subject does not have the template's topology and only distances were given.
    LandmarkError
        A registration without the subject's landmarks.
    """
    distances = template.distances if isinstance(template, TemplateSurface) else template
    check_template_distances(distances)
    same = len(distances.apex_mm) == len(vertices_mm) and (
        not isinstance(template, TemplateSurface) or np.array_equal(template.faces, np.asarray(faces)))
    if not same:
        if not isinstance(template, TemplateSurface):
            raise SurfaceError(f"the template has {len(distances.apex_mm)} vertices, the subject {len(vertices_mm)}: "
                               "give the template surface (read_template) to register the subject to it")
        if landmarks is None:
            raise LandmarkError("registering a subject to the template needs the subject's landmarks")
        distances = register_to_template(vertices_mm, faces, landmarks, template).distances
    return parcellate(vertices_mm, faces, distances=distances, **parcellate_options)


def write_template(path, template: Template) -> None:
    """The template as a VTK surface with its distances as point data (:data:`TEMPLATE_FIELDS`)."""
    from ..io import write_vtk_polydata

    d = template.distances
    write_vtk_polydata(path, template.vertices_mm, template.faces,
                       point_data=dict(zip(TEMPLATE_FIELDS, (d.tricuspid_mm, d.pulmonary_mm, d.apex_mm))))


def read_template(path) -> TemplateSurface:
    """A template file written by :func:`write_template` (``rvparc template``).

    Raises
    ------
    SurfaceError
        A file without the template's point data.
    """
    from ..io import read_mesh

    mesh = read_mesh(path)
    missing = [name for name in TEMPLATE_FIELDS if name not in mesh.point_data]
    if missing:
        raise SurfaceError(f"{Path(path).name} is not a template: it has no {', '.join(missing)} point data (make one "
                           "with rvparc template)")
    t, p, a = (np.asarray(mesh.point_data[name], dtype=np.float64).ravel() for name in TEMPLATE_FIELDS)
    distances = SurfaceDistances(tricuspid_mm=t, pulmonary_mm=p, apex_mm=a)
    check_template_distances(distances, Path(path).name)
    return TemplateSurface(np.asarray(mesh.vertices_mm, dtype=np.float64), np.asarray(mesh.faces, dtype=np.int64),
                           distances)


def read_template_distances(path) -> SurfaceDistances:
    """The surface distances of a template file (:func:`read_template`)."""
    return read_template(path).distances

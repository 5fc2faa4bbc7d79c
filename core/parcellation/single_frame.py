"""The method for one frame (METHOD.md §2-4): distances, tetrahedra, harmonic fields, exact regions."""
from __future__ import annotations

import time
from contextlib import contextmanager
from dataclasses import dataclass, field

import numpy as np

from ..errors import FrameError, MeshingError, OptionError
from ..landmarks import Landmarks, validate_landmarks
from ..mesh.closest_points import surface_values_at
from ..mesh.surface_checks import check_surface
from ..mesh.topology import compact
from ..mesh.volume import MM3_PER_ML, enclosed_volume_ml, tetra_volumes_mm3
from ..workers import run_beside, workers_available
from .clipping import REGIONS, PartitionedMesh, partition_volume
from .geodesics import SurfaceDistances, surface_distances
from .harmonic import harmonic_extension
from .tetrahedralise import DEFAULT_MESH, MeshSettings, VolumeMesh, tetrahedralise


@dataclass(frozen=True)
class RegionMesh:
    """One region as a tetrahedral sub-mesh (points_mm (k, 3), tets (t, 4)) and its closed boundary."""

    name: str
    points_mm: np.ndarray
    tets: np.ndarray

    @property
    def volume_ml(self) -> float:
        return float(tetra_volumes_mm3(self.points_mm, self.tets).sum() / MM3_PER_ML)

    def boundary_surface(self) -> tuple[np.ndarray, np.ndarray]:
        """(vertices_mm, faces) of the region's outer surface, faces oriented outward."""
        used, faces = compact(VolumeMesh(self.points_mm, self.tets).boundary_faces())
        return self.points_mm[used], faces


@dataclass(frozen=True)
class Parcellation:
    """Regional volumes of one frame and what they were computed from.

    volumes_ml: inlet, outflow (RVOT), apical volumes (ml); enclosed_volume_ml: the surface's volume
    by the divergence theorem; volume_mesh_volume_ml: the tetrahedra's volume (= sum of the regions);
    distances: the surface distances d_t, d_p, d_a (mm); fields: u_t, u_p, u_a (mm) at the volume
    mesh points; timings_s: seconds per stage (one stage ``geodesics_and_tetrahedralise`` where the two ran
    side by side, its wall time); error_ml: each region's estimated discretisation error
    (ml) where the volume mesh came in two levels (:func:`.cycle.discretisation_error_ml`), else empty.
    """

    volumes_ml: dict[str, float]
    enclosed_volume_ml: float
    volume_mesh_volume_ml: float
    distances: SurfaceDistances
    volume_mesh: VolumeMesh
    fields: np.ndarray
    partition: PartitionedMesh
    timings_s: dict[str, float] = field(default_factory=dict)
    error_ml: dict[str, float] = field(default_factory=dict)

    @property
    def relative_volume_difference(self) -> float:
        """(volume-mesh volume − enclosed volume) / enclosed volume."""
        return (self.volume_mesh_volume_ml - self.enclosed_volume_ml) / self.enclosed_volume_ml

    def region(self, name: str) -> RegionMesh:
        """The tetrahedral sub-mesh of one region ('inlet', 'outflow' or 'apical')."""
        used, tets = compact(self.partition.tets[self.partition.region == REGIONS.index(name)])
        return RegionMesh(name, self.partition.points_mm[used], tets)

    def display_surface(self, name: str) -> tuple[np.ndarray, np.ndarray]:
        """(vertices_mm, faces) of one region's surface for display: closed, every edge on two faces, every
        vertex one fan, without slivers (:func:`.manifold.solid_surface`; Blender's region objects). Its
        volume can differ from the region's by a few tetrahedra at pinches: measure with :meth:`region`."""
        from ..mesh.manifold import solid_surface

        clean = solid_surface(self.partition.points_mm, self.partition.tets,
                              self.partition.region == REGIONS.index(name))
        return clean.vertices_mm, clean.faces


class _Stopwatch:
    def __init__(self):
        self.seconds: dict[str, float] = {}

    @contextmanager
    def stage(self, name: str):
        start = time.perf_counter()
        yield
        self.seconds[name] = self.seconds.get(name, 0.0) + time.perf_counter() - start


DISTANCES_BESIDE_MESH_VERTICES = 15_000
"""From this many vertices a surface's exact geodesics are computed in a child process while this one
runs fTetWild (:func:`..workers.run_beside`): both are single-threaded, and each is about half of a large
frame (40k vertices: 17 s and 16 s); below it the child's start (about a second) is not repaid."""


def _distances_beside_the_mesh(vertices_mm: np.ndarray, distance_method: str) -> bool:
    """Whether the exact geodesics go to a child process beside fTetWild (a large surface, workers
    available: :func:`..workers.workers_available`)."""
    return (distance_method == "geodesic" and len(vertices_mm) >= DISTANCES_BESIDE_MESH_VERTICES
            and workers_available())


MAX_VOLUME_MISMATCH = 0.01
"""A volume mesh whose volume differs from the surface's enclosed volume by more than this fraction is
refused: the regions would not measure the surface (a self-intersection or a gap the checks missed)."""


def parcellate(
    vertices_mm: np.ndarray,
    faces: np.ndarray,
    landmarks: Landmarks | None = None,
    *,
    distances: SurfaceDistances | None = None,
    volume_mesh: VolumeMesh | None = None,
    boundary_values: np.ndarray | None = None,
    mesh_settings: MeshSettings = DEFAULT_MESH,
    name: str | None = None,
    distance_method: str = "geodesic",
    check_intersections: bool = True,
) -> Parcellation:
    """Parcellate one closed, outward-oriented surface into inlet, outflow and apical volumes.

    Parameters
    ----------
    vertices_mm : (n, 3) float array
        Vertices (mm) of a surface that meets the input contract (:func:`.surface_checks.check_surface`;
        :func:`.prepare.prepare_surface` makes one from a raw file).
    faces : (m, 3) int array
        Triangles, 0-based, oriented outward.
    landmarks : Landmarks, optional
        Landmark vertex sets: the surface distances are computed on this surface (an ED frame).
    distances : SurfaceDistances, optional
        Instead of ``landmarks``: distances carried from another frame by vertex correspondence
        (METHOD.md §5).
    volume_mesh : VolumeMesh, optional
        Tetrahedra of this surface, to skip the tetrahedralisation.
    distance_method : 'geodesic' or 'heat'
        How d_t, d_p, d_a are computed from ``landmarks``: exact geodesics (the method) or the heat
        method (:mod:`.heat_distances`, the paper's alternative).
    boundary_values : (b, 3) float array, optional
        With ``volume_mesh``: d_t, d_p, d_a (mm) at its boundary points (``volume_mesh.boundary_nodes()``),
        instead of interpolating the distances at their closest surface points (a mesh carried from ED
        keeps its points' places on the surface: :mod:`.mesh_motion`).
    mesh_settings : MeshSettings
        How fTetWild meshes the cavity when no ``volume_mesh`` is given.
    name : str, optional
        What the frame is ("ES frame"), for messages.
    check_intersections : bool
        Refuse a surface whose faces cross (default). A frame on a carried ``volume_mesh`` may skip it:
        the carried mesh's signed volumes still measure the surface, and its folds are counted where it
        was moved (:mod:`.cycle`).

    Returns
    -------
    Parcellation

    Raises
    ------
    SurfaceError
        The surface does not meet the input contract.
    LandmarkError, FrameError, OptionError
        Landmarks or carried distances that do not fit; both or neither given.
    MeshingError
        The volume mesh could not be made or does not fill the surface (within :data:`MAX_VOLUME_MISMATCH`).

    Examples
    --------
    >>> from rv_parcellation.core.inputs.phantom import make_phantom
    >>> p = make_phantom(resolution=16)
    >>> result = parcellate(p.ed_vertices_mm, p.faces, p.landmarks)
    >>> sorted(result.volumes_ml)
    ['apical', 'inlet', 'outflow']
    >>> abs(sum(result.volumes_ml.values()) / result.enclosed_volume_ml - 1) < 0.01   # the regions fill the cavity
    True
    """
    if (landmarks is None) == (distances is None):
        raise OptionError("give either landmarks (distances computed here) or distances (carried from ED)")
    carried = distances is not None
    name = name or ("this frame" if carried else "the surface")
    vertices_mm = np.asarray(vertices_mm, dtype=np.float64)
    faces = np.asarray(faces, dtype=np.int64)
    clock = _Stopwatch()
    if landmarks is not None:
        validate_landmarks(landmarks, len(vertices_mm))
    elif len(distances.apex_mm) != len(vertices_mm):
        raise FrameError(f"the carried distances are for {len(distances.apex_mm)} vertices, {name} has "
                         f"{len(vertices_mm)}: frames must share the ED topology")
    with clock.stage("checks"):
        check_surface(vertices_mm, faces, name, carried=carried, intersections=check_intersections)
    if distances is None and volume_mesh is None and _distances_beside_the_mesh(vertices_mm, distance_method):
        with clock.stage("geodesics_and_tetrahedralise"):  # in parallel: one stage, its wall time
            distances, volume_mesh = run_beside(surface_distances, (vertices_mm, faces, landmarks, distance_method),
                                                lambda: tetrahedralise(vertices_mm, faces, mesh_settings))
    if distances is None:
        with clock.stage("geodesics"):
            distances = surface_distances(vertices_mm, faces, landmarks, distance_method)
    if volume_mesh is None:
        with clock.stage("tetrahedralise"):
            volume_mesh = tetrahedralise(vertices_mm, faces, mesh_settings)
    enclosed_ml = enclosed_volume_ml(vertices_mm, faces)
    mesh_ml = volume_mesh.volume_ml
    if not abs(mesh_ml - enclosed_ml) <= MAX_VOLUME_MISMATCH * enclosed_ml:
        raise MeshingError(
            f"the volume mesh of {name} holds {mesh_ml:.3f} ml but the surface encloses {enclosed_ml:.3f} ml "
            f"({100 * (mesh_ml - enclosed_ml) / enclosed_ml:+.2f}%, more than {100 * MAX_VOLUME_MISMATCH:g}%): the "
            "regions would not measure this surface; check it for self-intersections or gaps")
    with clock.stage("boundary_values"):
        nodes = volume_mesh.boundary_nodes()
        if boundary_values is None:
            values = surface_values_at(volume_mesh.points_mm[nodes], vertices_mm, faces, distances.as_columns())
        elif np.shape(boundary_values) != (len(nodes), 3):
            raise OptionError(f"boundary_values have shape {np.shape(boundary_values)}: the volume mesh has "
                              f"{len(nodes)} boundary points, one row of (d_t, d_p, d_a) each")
        else:
            values = np.asarray(boundary_values, dtype=np.float64)
    with clock.stage("laplace"):
        fields = harmonic_extension(volume_mesh, nodes, values)
    with clock.stage("clipping"):
        partition = partition_volume(volume_mesh.points_mm, volume_mesh.tets, fields)
        volumes = partition.volumes_ml()
    return Parcellation(
        volumes_ml=volumes,
        enclosed_volume_ml=enclosed_ml,
        volume_mesh_volume_ml=mesh_ml,
        distances=distances,
        volume_mesh=volume_mesh,
        fields=fields,
        partition=partition,
        timings_s=clock.seconds,
    )

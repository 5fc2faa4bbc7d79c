"""The method for one frame (METHOD.md §2-4): distances, tetrahedra, harmonic fields, exact regions."""
from __future__ import annotations

import time
from contextlib import contextmanager
from dataclasses import dataclass, field

import numpy as np

from .clipping import REGIONS, PartitionedMesh, partition_volume
from .geodesics import SurfaceDistances, landmark_distances
from .harmonic import harmonic_extension, surface_values_at
from .landmarks import Landmarks, validate_landmarks
from .repair import check_closed_outward
from .tetrahedralise import VolumeMesh, tetrahedralise
from .volume import MM3_PER_ML, enclosed_volume_ml, tetra_volumes_mm3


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
        faces = VolumeMesh(self.points_mm, self.tets).boundary_faces()
        used, faces = np.unique(faces, return_inverse=True)
        return self.points_mm[used], faces.reshape(-1, 3)


@dataclass(frozen=True)
class Parcellation:
    """Regional volumes of one frame and what they were computed from.

    volumes_ml: inlet, outflow (RVOT), apical volumes (ml); enclosed_volume_ml: the surface's volume
    by the divergence theorem; volume_mesh_volume_ml: the tetrahedra's volume (= sum of the regions);
    distances: the surface distances d_t, d_p, d_a (mm); fields: u_t, u_p, u_a (mm) at the volume
    mesh points; timings_s: seconds per stage.
    """

    volumes_ml: dict[str, float]
    enclosed_volume_ml: float
    volume_mesh_volume_ml: float
    distances: SurfaceDistances
    volume_mesh: VolumeMesh
    fields: np.ndarray
    partition: PartitionedMesh
    timings_s: dict[str, float] = field(default_factory=dict)

    @property
    def relative_volume_difference(self) -> float:
        """(volume-mesh volume − enclosed volume) / enclosed volume."""
        return (self.volume_mesh_volume_ml - self.enclosed_volume_ml) / self.enclosed_volume_ml

    def region(self, name: str) -> RegionMesh:
        """The tetrahedral sub-mesh of one region ('inlet', 'outflow' or 'apical')."""
        tets = self.partition.tets[self.partition.region == REGIONS.index(name)]
        used, tets = np.unique(tets, return_inverse=True)
        return RegionMesh(name, self.partition.points_mm[used], tets.reshape(-1, 4))


class _Stopwatch:
    def __init__(self):
        self.seconds: dict[str, float] = {}

    @contextmanager
    def stage(self, name: str):
        start = time.perf_counter()
        yield
        self.seconds[name] = self.seconds.get(name, 0.0) + time.perf_counter() - start


def parcellate(
    vertices_mm: np.ndarray,
    faces: np.ndarray,
    landmarks: Landmarks | None = None,
    *,
    distances: SurfaceDistances | None = None,
    volume_mesh: VolumeMesh | None = None,
    edge_length_fraction: float = 0.05,
    envelope_fraction: float = 1e-3,
    optimize_tetrahedra: bool = False,
) -> Parcellation:
    """Parcellate one closed, outward-oriented surface (mm) into inlet, outflow and apical volumes.

    Give ``landmarks`` to compute the surface distances on this surface (an ED frame), or
    ``distances`` carried from another frame by vertex correspondence (METHOD.md §5). A
    ``volume_mesh`` of this surface may be given to skip the tetrahedralisation; otherwise the last
    three options go to :func:`.tetrahedralise.tetrahedralise`.
    """
    if (landmarks is None) == (distances is None):
        raise ValueError("give either landmarks (distances computed here) or distances (carried from ED)")
    vertices_mm = np.asarray(vertices_mm, dtype=np.float64)
    faces = np.asarray(faces, dtype=np.int64)
    clock = _Stopwatch()
    if landmarks is not None:
        validate_landmarks(landmarks, len(vertices_mm))
    elif len(distances.apex_mm) != len(vertices_mm):
        raise ValueError(f"the carried distances are for {len(distances.apex_mm)} vertices, this frame has "
                         f"{len(vertices_mm)}: frames must share the ED topology")
    check_closed_outward(vertices_mm, faces)
    if distances is None:
        with clock.stage("geodesics"):
            distances = landmark_distances(vertices_mm, faces, landmarks)
    if volume_mesh is None:
        with clock.stage("tetrahedralise"):
            volume_mesh = tetrahedralise(vertices_mm, faces, edge_length_fraction, envelope_fraction, optimize_tetrahedra)
    with clock.stage("boundary_values"):
        nodes = volume_mesh.boundary_nodes()
        values = surface_values_at(volume_mesh.points_mm[nodes], vertices_mm, faces, distances.as_columns())
    with clock.stage("laplace"):
        fields = harmonic_extension(volume_mesh, nodes, values)
    with clock.stage("clipping"):
        partition = partition_volume(volume_mesh.points_mm, volume_mesh.tets, fields)
        volumes = partition.volumes_ml()
    return Parcellation(
        volumes_ml=volumes,
        enclosed_volume_ml=enclosed_volume_ml(vertices_mm, faces),
        volume_mesh_volume_ml=volume_mesh.volume_ml,
        distances=distances,
        volume_mesh=volume_mesh,
        fields=fields,
        partition=partition,
        timings_s=clock.seconds,
    )

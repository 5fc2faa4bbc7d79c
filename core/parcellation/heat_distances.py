"""Heat-method distances (Crane, Weischedel & Wardetzky 2013): the paper's smooth alternative to exact
geodesics (METHOD.md §11), as ``--distances heat``.

Three sparse solves per landmark set on the cotangent Laplacian L and the lumped mass matrix M (one
factorisation of M + tL shared by the three sets, one of L): heat u from the set for a time
t = (mean edge length)², the normalised field X = −∇u/|∇u| per face, and the Poisson equation whose
solution has gradient X, with φ = 0 on the set (Dirichlet, which keeps the distance exact at the
sources). Distances come out in mm, smooth, and a little larger than the exact polyhedral geodesics near
the sources (the method's known smoothing error, of order the mesh size).
"""
from __future__ import annotations

import numpy as np
from scipy.sparse import diags
from scipy.sparse.linalg import splu

from ..landmarks import Landmarks
from ..mesh.cotangent import corner_cotangents, cotangent_laplacian, face_gradients
from .geodesics import SurfaceDistances

__all__ = ["heat_distance_mm", "heat_landmark_distances"]


def _mass_and_divergence(v: np.ndarray, f: np.ndarray):
    """Lumped vertex areas (n,) and a function X (m, 3) -> integrated divergence per vertex (n,)."""
    n = len(v)
    x0, x1, x2 = v[f[:, 0]], v[f[:, 1]], v[f[:, 2]]
    area = 0.5 * np.linalg.norm(np.cross(x1 - x0, x2 - x0), axis=1)
    mass = np.bincount(f.ravel(), weights=np.repeat(area / 3.0, 3), minlength=n)
    cot = corner_cotangents(v, f)

    def divergence(field: np.ndarray) -> np.ndarray:
        out = np.zeros(n)
        for k in range(3):  # at corner k: ½ Σ cot θ_opposite(e) (e · X) over its two edges e
            i, j, o = f[:, k], f[:, (k + 1) % 3], f[:, (k + 2) % 3]
            e_ij, e_io = v[j] - v[i], v[o] - v[i]
            value = 0.5 * (cot[:, (k + 2) % 3] * np.einsum("ij,ij->i", e_ij, field)
                           + cot[:, (k + 1) % 3] * np.einsum("ij,ij->i", e_io, field))
            out += np.bincount(i, weights=value, minlength=n)
        return out

    return mass, divergence


def heat_distance_mm(vertices_mm: np.ndarray, faces: np.ndarray, sources_sets: list[np.ndarray],
                     time_factor: float = 1.0) -> list[np.ndarray]:
    """Heat-method distances (mm) from each vertex set in ``sources_sets`` (module docstring).

    Parameters
    ----------
    vertices_mm : (n, 3) float array
        A closed surface (mm).
    faces : (m, 3) int array
        Its triangles.
    sources_sets : list of int arrays
        Vertex sets; one distance field each.
    time_factor : float
        t = time_factor × (mean edge length)² (Crane et al.'s recommendation: 1).

    Returns
    -------
    list of (n,) float64 arrays
    """
    v = np.asarray(vertices_mm, dtype=np.float64)
    f = np.asarray(faces, dtype=np.int64)
    n = len(v)
    edges = np.concatenate([v[f[:, 1]] - v[f[:, 0]], v[f[:, 2]] - v[f[:, 1]], v[f[:, 0]] - v[f[:, 2]]])
    t = time_factor * float(np.linalg.norm(edges, axis=1).mean()) ** 2
    laplacian = cotangent_laplacian(v, f)
    mass, divergence = _mass_and_divergence(v, f)
    heat = splu((diags(mass) + t * laplacian).tocsc(), permc_spec="COLAMD")
    out = []
    for sources in sources_sets:
        sources = np.unique(np.asarray(sources, dtype=np.int64))
        start = np.zeros(n)
        start[sources] = 1.0
        u = heat.solve(mass * start)
        gradient = face_gradients(v, f, u)
        length = np.linalg.norm(gradient, axis=1)
        field = -gradient / np.where(length > 0, length, np.inf)[:, None]
        free = np.setdiff1d(np.arange(n), sources)
        phi = np.zeros(n)
        rows = laplacian[free]
        # L is −Δ: L φ = −div X, with φ = 0 on the sources
        phi[free] = splu(rows[:, free].tocsc(), permc_spec="COLAMD").solve(-divergence(field)[free])
        out.append(phi - phi[sources].min())
    return out


def heat_landmark_distances(vertices_mm: np.ndarray, faces: np.ndarray, landmarks: Landmarks) -> SurfaceDistances:
    """d_t, d_p, d_a by the heat method (the drop-in for :func:`.geodesics.landmark_distances`)."""
    t, p, a = heat_distance_mm(vertices_mm, faces, [landmarks.tricuspid, landmarks.pulmonary, landmarks.apex])
    return SurfaceDistances(tricuspid_mm=t, pulmonary_mm=p, apex_mm=a)

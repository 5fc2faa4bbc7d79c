"""The local anatomical frame on the RV surface (paper §2.2, eq. 4–6; METHOD.md §6).

A Laplace–Beltrami field u on the surface (cotangent weights, one sparse solve) is 0 at the apex and 1 at
both valves (the paper prints 0 for both: a typo). Per face, the longitudinal direction is l = ∇u/|∇u|,
the outward normal n, and the circumferential direction c = l × n, so (l, c, n) is a right-handed
orthonormal frame. The global longitudinal axis is the area-weighted mean of l over the myocardial faces;
the two global circumferential directions are orthogonal to it (the first towards the tricuspid side of
the pulmonary valve, so that it has an anatomical meaning, the second completing the frame).

Valve faces are not myocardium: those the repair or a preset labels, and every face whose three vertices
are in the valve landmark sets. Faces where ∇u nearly vanishes (below 1e-3 of its median) have no
direction: they are flagged, never given a random one.
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from scipy.sparse.linalg import splu

from ..errors import LandmarkError
from ..landmarks import Landmarks
from ..mesh.cotangent import cotangent_laplacian, face_gradients

__all__ = ["AnatomicalFrame", "anatomical_frame"]

FLAT_GRADIENT = 1e-3
"""A face whose |∇u| is below this fraction of the median over the surface has no longitudinal direction."""


@dataclass(frozen=True)
class AnatomicalFrame:
    """Per-face anatomical directions of a surface (m faces, n vertices).

    Attributes
    ----------
    u : (n,) float64 array
        The Laplace–Beltrami field: 0 at the apex set, 1 at the valve sets (unitless).
    gradient : (m, 3) float64 array
        ∇u on each face (1/mm).
    longitudinal, circumferential, normal : (m, 3) float64 arrays
        Unit l, c = l × n and outward n per face; l and c are NaN where ``undefined``.
    area_mm2 : (m,) float64 array
        Face areas (mm²).
    valve_faces : (m,) bool array
        Faces that are valve, not myocardium.
    undefined : (m,) bool array
        Faces where ∇u is too small to give a direction.
    global_longitudinal : (3,) float64 array
        The normalised area-weighted mean of l over the myocardial faces (from the apex towards the valves).
    global_circumferential : (2, 3) float64 array
        Two unit directions orthogonal to it and to each other.
    """

    u: np.ndarray
    gradient: np.ndarray
    longitudinal: np.ndarray
    circumferential: np.ndarray
    normal: np.ndarray
    area_mm2: np.ndarray
    valve_faces: np.ndarray
    undefined: np.ndarray
    global_longitudinal: np.ndarray
    global_circumferential: np.ndarray

    @property
    def myocardial(self) -> np.ndarray:
        """(m,) bool: faces that are myocardium and have a direction (the faces means are taken over)."""
        return ~self.valve_faces & ~self.undefined


def _valve_faces(faces: np.ndarray, landmarks: Landmarks, labelled: np.ndarray | None, n_vertices: int) -> np.ndarray:
    in_valves = np.zeros(n_vertices, dtype=bool)
    in_valves[np.concatenate([landmarks.tricuspid, landmarks.pulmonary])] = True
    valve = in_valves[faces].all(axis=1)
    if labelled is not None:
        valve |= np.asarray(labelled, dtype=bool)
    return valve


def anatomical_frame(vertices_mm: np.ndarray, faces: np.ndarray, landmarks: Landmarks,
                     valve_faces: np.ndarray | None = None) -> AnatomicalFrame:
    """The anatomical frame of a closed, outward surface (module docstring).

    Parameters
    ----------
    vertices_mm : (n, 3) float array
        Vertices (mm).
    faces : (m, 3) int array
        Triangles, 0-based, oriented outward.
    landmarks : Landmarks
        Apex (u = 0) and valve (u = 1) vertex sets.
    valve_faces : (m,) bool array, optional
        Faces known to be valve (from the repair or a preset).

    Returns
    -------
    AnatomicalFrame

    Raises
    ------
    LandmarkError
        No surface face is myocardium with a direction (the landmarks cover the surface).
    """
    v = np.asarray(vertices_mm, dtype=np.float64)
    f = np.asarray(faces, dtype=np.int64)
    n = len(v)
    fixed = np.concatenate([landmarks.apex, landmarks.tricuspid, landmarks.pulmonary])
    values = np.concatenate([np.zeros(len(landmarks.apex)), np.ones(len(fixed) - len(landmarks.apex))])
    free = np.setdiff1d(np.arange(n), fixed)
    u = np.zeros(n)
    u[fixed] = values
    if len(free):
        L = cotangent_laplacian(v, f)
        rows = L[free]
        # COLAMD: MMD's fill-in grows tenfold on regular (subdivided) meshes of 40k vertices
        u[free] = splu(rows[:, free].tocsc(), permc_spec="COLAMD").solve(-(rows[:, fixed] @ values))
    gradient = face_gradients(v, f, u)
    magnitude = np.linalg.norm(gradient, axis=1)
    raw_normal = np.cross(v[f[:, 1]] - v[f[:, 0]], v[f[:, 2]] - v[f[:, 0]])
    area = 0.5 * np.linalg.norm(raw_normal, axis=1)
    normal = raw_normal / np.where(area > 0, 2 * area, np.inf)[:, None]
    valve = _valve_faces(f, landmarks, valve_faces, n)
    positive = magnitude[~valve & (area > 0)]
    undefined = (magnitude <= FLAT_GRADIENT * (np.median(positive) if positive.size else 0.0)) | (area <= 0)
    longitudinal = np.where(undefined[:, None], np.nan, gradient / np.where(magnitude > 0, magnitude, 1.0)[:, None])
    # l lies in the face's plane (a gradient of a linear field on it), so c = l x n is unit and tangent
    circumferential = np.cross(longitudinal, normal)
    myocardial = ~valve & ~undefined
    if not myocardial.any():
        raise LandmarkError("no face of the surface is myocardium with a direction: the landmark sets cover it")
    mean = (area[myocardial, None] * longitudinal[myocardial]).sum(axis=0)
    axis = mean / np.linalg.norm(mean)
    tricuspid_centre = v[landmarks.tricuspid].mean(axis=0)
    pulmonary_centre = v[landmarks.pulmonary].mean(axis=0)
    across = tricuspid_centre - pulmonary_centre
    across -= (across @ axis) * axis
    if np.linalg.norm(across) < 1e-9 * max(np.linalg.norm(tricuspid_centre - pulmonary_centre), 1e-300):
        across = np.cross(axis, [1.0, 0.0, 0.0] if abs(axis[0]) < 0.9 else [0.0, 1.0, 0.0])
    first = across / np.linalg.norm(across)
    return AnatomicalFrame(u, gradient, longitudinal, circumferential, normal, area, valve, undefined, axis,
                           np.stack([first, np.cross(axis, first)]))

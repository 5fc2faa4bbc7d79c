"""Cotangent operators of a triangle surface: corner cotangents, the cotangent Laplacian, face gradients.

Shared by the anatomical frame (paper eq. 4–5), the heat method and the remodelling's reconstruction.
"""
from __future__ import annotations

import numpy as np
from scipy.sparse import coo_matrix

__all__ = ["corner_cotangents", "cotangent_laplacian", "face_gradients"]


def corner_cotangents(vertices_mm: np.ndarray, faces: np.ndarray) -> np.ndarray:
    """(m, 3) the cotangent of each face's angle at each corner (0 on zero-area faces)."""
    v = np.asarray(vertices_mm, dtype=np.float64)
    f = np.asarray(faces, dtype=np.int64)
    cot = np.empty((len(f), 3))
    for k in range(3):
        a, b = v[f[:, (k + 1) % 3]] - v[f[:, k]], v[f[:, (k + 2) % 3]] - v[f[:, k]]
        cross = np.linalg.norm(np.cross(a, b), axis=1)
        cot[:, k] = np.einsum("ij,ij->i", a, b) / np.where(cross > 0, cross, np.inf)
    return cot


def cotangent_laplacian(vertices_mm: np.ndarray, faces: np.ndarray):
    """The cotangent Laplacian L (n, n), CSR: L_ij = -(cot a_ij + cot b_ij) / 2, rows summing to 0.

    Positive semi-definite; the angles are those opposite edge ij in its two faces. Degenerate faces
    (zero area) add nothing.
    """
    f = np.asarray(faces, dtype=np.int64)
    cot = corner_cotangents(vertices_mm, f)
    # the angle at corner k is opposite the edge (k+1, k+2)
    i = np.concatenate([f[:, (k + 1) % 3] for k in range(3)])
    j = np.concatenate([f[:, (k + 2) % 3] for k in range(3)])
    half = 0.5 * cot.T.ravel()
    n = len(vertices_mm)
    off = coo_matrix((-np.concatenate([half, half]), (np.concatenate([i, j]), np.concatenate([j, i]))),
                     shape=(n, n)).tocsr()
    diagonal = -np.asarray(off.sum(axis=1)).ravel()
    return (off + coo_matrix((diagonal, (np.arange(n), np.arange(n))), shape=(n, n))).tocsr()


def face_gradients(vertices_mm: np.ndarray, faces: np.ndarray, values: np.ndarray) -> np.ndarray:
    """∇ of a piecewise-linear vertex field on each face, (m, 3) in units of ``values`` per mm.

    Zero on zero-area faces.
    """
    v = np.asarray(vertices_mm, dtype=np.float64)
    f = np.asarray(faces, dtype=np.int64)
    x0, x1, x2 = v[f[:, 0]], v[f[:, 1]], v[f[:, 2]]
    normal = np.cross(x1 - x0, x2 - x0)
    twice_area_sq = np.einsum("ij,ij->i", normal, normal)
    u = np.asarray(values, dtype=np.float64)[f]
    # grad u = sum_k u_k (n x e_k) / |n|^2, e_k the edge opposite corner k, counter-clockwise
    grad = (u[:, :1] * np.cross(normal, x2 - x1) + u[:, 1:2] * np.cross(normal, x0 - x2)
            + u[:, 2:] * np.cross(normal, x1 - x0))
    return grad / np.where(twice_area_sq > 0, twice_area_sq, np.inf)[:, None]

"""Rebuilding a surface from its local description (paper §2.4; METHOD.md §8), in two variants.

Unknowns: the vertex positions x (n, 3) and one 3 x 3 frame f_t per face. The energy (λ1 = λ2 = 1, as in
the paper) is

    λ1 Σ_t Σ_(a,b) edges of t ‖x_a − x_b − f_t (a_ta − a_tb)‖²  +  λ2 Σ_interior edges ‖f_i − f_j R_ij‖²_F,

each face's three edges (so each edge once per adjacent face), with one vertex and one frame held (the
gauge, by default those of an anchor face, which the caller picks where the surface should stay put).

- **Linear**: f_t is any 3 x 3 matrix; the energy is a sparse linear least-squares problem. It separates
  into three identical problems, one per spatial coordinate (row k of every f_t goes with coordinate k
  of every x), so one factorisation of the normal equations serves all three.
- **Log-domain**: f_t = exp([v_t]×) is a rotation by construction; the energy is non-linear in v and is
  minimised by L-BFGS (scipy) with the analytic gradient (the closed-form derivative of the rotation
  exponential, Gallego & Yezzi 2015). Started from the reference mesh (its frames) or from the linear
  solution with each frame projected to the nearest rotation. On strongly bent surfaces the linear
  variant shrinks: its frames are not rotations (det f_t < 1) and the surface comes out smaller.
"""
from __future__ import annotations

import time
from dataclasses import dataclass

import numpy as np
from scipy.optimize import minimize
from scipy.sparse import coo_matrix, csc_matrix
from scipy.sparse.linalg import splu

from ..errors import OptionError, SurfaceError
from .local_description import LocalDescription, face_frames

__all__ = ["Reconstruction", "reconstruct_linear", "reconstruct_log", "energy", "rotation_exp", "rotation_log",
           "nearest_rotation", "METHODS"]

METHODS = ("log", "linear")
VERTEX_LIMIT = 12000
"""The log-domain reconstruction refuses larger surfaces: its Gauss–Newton factorisation fills in faster
than the mesh grows (6k vertices: 1.2 s per factorisation, 0.9 GB in all). Local/global (ARAP-style)
steps, which need only a Laplacian's factor, were tried and dropped: 12,000 steps to come within 0.03 mm
of the Gauss–Newton answer on a 457-vertex mesh that Gauss–Newton solves in 61 steps (0.6 s)."""
_EDGES = ((0, 1), (1, 2), (2, 0))


@dataclass(frozen=True)
class Reconstruction:
    """A surface rebuilt from a description.

    Attributes
    ----------
    vertices_mm : (n, 3) float64 array
        The vertices (mm), in the description's numbering.
    frames : (m, 3, 3) float64 array
        The face frames f_t (rotations for 'log').
    energy : float
        The energy at the solution (mm² for the edge term plus the dimensionless frame term).
    iterations : int
        L-BFGS iterations (0 for 'linear').
    seconds : float
        Wall time.
    method : str
        'linear' or 'log'.
    """

    vertices_mm: np.ndarray
    frames: np.ndarray
    energy: float
    iterations: int
    seconds: float
    method: str


def _edge_vectors(description: LocalDescription) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Per face and edge (m, 3): tail and head vertices and the local vector a_tail − a_head (m, 3, 3)."""
    f, a = description.faces, description.coords_mm
    tails = np.stack([f[:, i] for i, _ in _EDGES], axis=1)
    heads = np.stack([f[:, j] for _, j in _EDGES], axis=1)
    d = np.zeros((len(f), 3, 3))
    d[:, :, :2] = np.stack([a[:, i] - a[:, j] for i, j in _EDGES], axis=1)
    return tails, heads, d


def _residuals(description: LocalDescription, x: np.ndarray, frames: np.ndarray, edges) -> tuple:
    """The energy's unweighted residuals: per face and edge x_a − x_b − f_t d (m, 3, 3), and per interior
    edge f_i − f_j R_ij (E, 3, 3); ``edges`` is :func:`_edge_vectors`."""
    tails, heads, d = edges
    i, j = description.edge_faces.T
    return (x[tails] - x[heads] - np.einsum("mab,meb->mea", frames, d),
            frames[i] - frames[j] @ description.rotation)


def _weighted_energy(description: LocalDescription, edge_residual: np.ndarray, frame_residual: np.ndarray) -> float:
    face_w, edge_w = description.weights()
    return float(np.einsum("m,mea,mea->", face_w, edge_residual, edge_residual)
                 + np.einsum("e,eab,eab->", edge_w, frame_residual, frame_residual))


def energy(description: LocalDescription, vertices_mm: np.ndarray, frames: np.ndarray, edges=None) -> float:
    """The reconstruction energy of vertex positions (n, 3) and frames (m, 3, 3) for ``description``
    (``edges``: :func:`_edge_vectors`, computed when not given)."""
    edges = _edge_vectors(description) if edges is None else edges
    return _weighted_energy(description, *_residuals(description, np.asarray(vertices_mm, dtype=np.float64),
                                                     frames, edges))


def _anchor(description: LocalDescription, reference_mm: np.ndarray, anchor_face: int) -> tuple[int, np.ndarray]:
    m = len(description.faces)
    if not 0 <= anchor_face < m:
        raise OptionError(f"anchor face {anchor_face} is not a face of the surface (0 to {m - 1})")
    face = description.faces[anchor_face:anchor_face + 1]
    return int(face[0, 0]), face_frames(reference_mm, face)[0]


def _linear_system(description: LocalDescription):
    """The matrix of one coordinate's least-squares problem: rows edge terms then frame terms; columns the
    n vertex coordinates then the 3 entries of row k of each face's frame."""
    f = description.faces
    n, m = int(f.max()) + 1, len(f)
    tails, heads, d = _edge_vectors(description)
    rows, cols, vals = [], [], []
    row = np.arange(3 * m).reshape(m, 3)
    rows += [row.ravel(), row.ravel()]
    cols += [tails.ravel(), heads.ravel()]
    vals += [np.ones(3 * m), -np.ones(3 * m)]
    for c in range(2):  # x_a − x_b − Σ_c f[k, c] d_c (d_2 = 0)
        rows.append(row.ravel())
        cols.append(n + 3 * np.repeat(np.arange(m), 3) + c)
        vals.append(-d[:, :, c].ravel())
    i, j = description.edge_faces.T
    e = len(i)
    frame_rows = 3 * m + np.arange(3 * e).reshape(e, 3)
    for c in range(3):  # f_i[k, c] − Σ_r f_j[k, r] R_ij[r, c]
        rows.append(frame_rows[:, c])
        cols.append(n + 3 * i + c)
        vals.append(np.ones(e))
        for r in range(3):
            rows.append(frame_rows[:, c])
            cols.append(n + 3 * j + r)
            vals.append(-description.rotation[:, r, c])
    shape = (3 * m + 3 * e, n + 3 * m)
    face_w, edge_w = description.weights()
    row_scale = np.sqrt(np.concatenate([np.repeat(face_w, 3), np.repeat(edge_w, 3)]))
    rows = np.concatenate(rows)
    return coo_matrix((np.concatenate(vals) * row_scale[rows], (rows, np.concatenate(cols))), shape=shape).tocsc(), n


def reconstruct_linear(description: LocalDescription, reference_mm: np.ndarray, anchor_face: int = 0) -> Reconstruction:
    """Minimise the energy over vertices and unconstrained 3 x 3 frames (a sparse linear least-squares problem).

    Parameters
    ----------
    description : LocalDescription
        What to rebuild.
    reference_mm : (n, 3) float array
        A surface with the same faces, giving the gauge: the anchor face's first vertex keeps its position
        and the anchor face keeps its frame.
    anchor_face : int
        The face held (pick one that the remodelling leaves unstrained).

    Returns
    -------
    Reconstruction

    Examples
    --------
    >>> from rv_parcellation.core.inputs.phantom import make_phantom
    >>> p = make_phantom(resolution=16)
    >>> from rv_parcellation.core.remodelling.local_description import describe
    >>> rebuilt = reconstruct_linear(describe(p.ed_vertices_mm, p.faces), p.ed_vertices_mm)
    >>> float(np.abs(rebuilt.vertices_mm - p.ed_vertices_mm).max()) < 1e-6    # a description rebuilds its surface
    True
    """
    start = time.perf_counter()
    reference_mm = np.asarray(reference_mm, dtype=np.float64)
    A, n = _linear_system(description)
    vertex, frame = _anchor(description, reference_mm, anchor_face)
    fixed = np.array([vertex, n + 3 * anchor_face, n + 3 * anchor_face + 1, n + 3 * anchor_face + 2])
    free = np.setdiff1d(np.arange(A.shape[1]), fixed)
    values = np.vstack([reference_mm[vertex], frame.T])  # (4, 3): per coordinate k, x_k and f[k, :]
    rhs = -(A[:, fixed] @ values)  # (rows, 3)
    Af = A[:, free]
    solution = splu((Af.T @ Af).tocsc(), permc_spec="COLAMD").solve(np.asarray(Af.T @ rhs))
    z = np.zeros((A.shape[1], 3))
    z[free], z[fixed] = solution, values
    vertices = z[:n]
    frames = np.transpose(z[n:].reshape(-1, 3, 3), (0, 2, 1))  # z[n + 3t + c, k] = f_t[k, c]
    return Reconstruction(vertices, frames, energy(description, vertices, frames), 0, time.perf_counter() - start,
                          "linear")


def _skew(v: np.ndarray) -> np.ndarray:
    """(k, 3, 3) [v]× of (k, 3) vectors."""
    s = np.zeros((len(v), 3, 3))
    s[:, 0, 1], s[:, 0, 2], s[:, 1, 2] = -v[:, 2], v[:, 1], -v[:, 0]
    s[:, 1, 0], s[:, 2, 0], s[:, 2, 1] = v[:, 2], -v[:, 1], v[:, 0]
    return s


def rotation_exp(v: np.ndarray) -> np.ndarray:
    """(k, 3, 3) exp([v]×) of rotation vectors (k, 3) (Rodrigues; Taylor series at small angles)."""
    v = np.asarray(v, dtype=np.float64)
    angle = np.linalg.norm(v, axis=1)
    small = angle < 1e-6
    safe = np.where(small, 1.0, angle)
    a = np.where(small, 1 - angle**2 / 6, np.sin(safe) / safe)
    b = np.where(small, 0.5 - angle**2 / 24, (1 - np.cos(safe)) / safe**2)
    k = _skew(v)
    return np.eye(3) + a[:, None, None] * k + b[:, None, None] * (k @ k)


def rotation_log(r: np.ndarray) -> np.ndarray:
    """(k, 3) rotation vectors of rotations (k, 3, 3), through unit quaternions (robust up to π)."""
    r = np.asarray(r, dtype=np.float64)
    trace = np.trace(r, axis1=1, axis2=2)
    q = np.empty((len(r), 4))  # (w, x, y, z), Shepperd's choice of the largest component
    cases = np.argmax(np.stack([trace, r[:, 0, 0], r[:, 1, 1], r[:, 2, 2]], axis=1), axis=1)
    for case in range(4):
        s = cases == case
        m = r[s]
        if case == 0:
            t = np.sqrt(1 + trace[s]) * 2
            q[s] = np.stack([t / 4, (m[:, 2, 1] - m[:, 1, 2]) / t, (m[:, 0, 2] - m[:, 2, 0]) / t,
                             (m[:, 1, 0] - m[:, 0, 1]) / t], axis=1)
            continue
        i = case - 1
        j, k = (i + 1) % 3, (i + 2) % 3
        t = np.sqrt(1 + m[:, i, i] - m[:, j, j] - m[:, k, k]) * 2
        comp = np.empty((s.sum(), 4))
        comp[:, 0] = (m[:, k, j] - m[:, j, k]) / t
        comp[:, 1 + i] = t / 4
        comp[:, 1 + j] = (m[:, j, i] + m[:, i, j]) / t
        comp[:, 1 + k] = (m[:, k, i] + m[:, i, k]) / t
        q[s] = comp
    q *= np.where(q[:, :1] < 0, -1.0, 1.0)
    vector_norm = np.linalg.norm(q[:, 1:], axis=1)
    angle = 2 * np.arctan2(vector_norm, q[:, 0])
    scale = np.where(vector_norm > 1e-12, angle / np.where(vector_norm > 1e-12, vector_norm, 1.0), 2.0)
    return q[:, 1:] * scale[:, None]


def nearest_rotation(m: np.ndarray) -> np.ndarray:
    """(k, 3, 3) the rotation nearest each 3 x 3 matrix (SVD; a reflection is corrected on the smallest axis)."""
    u, _, vt = np.linalg.svd(m)
    d = np.sign(np.linalg.det(u @ vt))
    u[:, :, 2] *= d[:, None]
    return u @ vt


def _rotation_derivatives(v: np.ndarray, r: np.ndarray) -> np.ndarray:
    """(k, 3 components, 3, 3): ∂R/∂v_c = ([v]× v_c + [v × (I − R) e_c]×) R / ‖v‖² (Gallego & Yezzi 2015);
    [e_c]× R at v = 0."""
    norm2 = np.einsum("ij,ij->i", v, v)
    small = norm2 < 1e-16
    out = np.empty((len(v), 3, 3, 3))
    kv = _skew(v)
    identity_minus_r = np.eye(3) - r
    for c in range(3):
        w = np.cross(v, identity_minus_r[:, :, c])
        generator = (kv * v[:, c, None, None] + _skew(w)) / np.where(small, 1.0, norm2)[:, None, None]
        generator[small] = _skew(np.eye(3)[c][None])[0]
        out[:, c] = generator @ r
    return out


def _log_energy_and_gradient(z, description, tails, heads, d, fixed_vertex, fixed_face, n):
    x = z[:3 * n].reshape(n, 3)
    v = z[3 * n:].reshape(-1, 3)
    r = rotation_exp(v)
    residual, s = _residuals(description, x, r, (tails, heads, d))
    i, j = description.edge_faces.T
    face_w, edge_w = description.weights()
    value = _weighted_energy(description, residual, s)
    residual = residual * face_w[:, None, None]
    s = s * edge_w[:, None, None]
    grad_x = np.zeros((n, 3))
    np.add.at(grad_x, tails.ravel(), 2 * residual.reshape(-1, 3))
    np.add.at(grad_x, heads.ravel(), -2 * residual.reshape(-1, 3))
    grad_r = -2 * np.einsum("mea,meb->mab", residual, d)
    np.add.at(grad_r, i, 2 * s)
    np.add.at(grad_r, j, -2 * s @ np.transpose(description.rotation, (0, 2, 1)))
    grad_v = np.einsum("mab,mcab->mc", grad_r, _rotation_derivatives(v, r))
    grad_x[fixed_vertex] = 0.0
    grad_v[fixed_face] = 0.0
    return value, np.concatenate([grad_x.ravel(), grad_v.ravel()])


class _JacobianPattern:
    """The Gauss–Newton Jacobian's sparsity, fixed by the topology: built once per solve, values per step.

    Rows: 9m edge residuals (face, edge, coordinate), then 9E frame residuals (adjacent faces, 3 x 3).
    Columns: the free unknowns among 3n vertex coordinates (vertex-major) and 3m rotation updates δ
    (face-major), the gauge's held columns left out. Each step computes only the entries' values and puts
    them into the fixed compressed-column arrays (a COO to CSC conversion per step was a quarter of the
    reconstruction's time).
    """

    def __init__(self, description: LocalDescription, tails: np.ndarray, heads: np.ndarray, n: int,
                 free: np.ndarray):
        m = len(description.faces)
        i, j = description.edge_faces.T
        e = len(i)
        row_edges = np.arange(9 * m).reshape(m, 3, 3)
        row_frames = 9 * m + np.arange(9 * e).reshape(e, 3, 3)
        rows, cols = [], []
        for a in range(3):
            rows += [row_edges[:, :, a].ravel(), row_edges[:, :, a].ravel()]
            cols += [3 * tails.ravel() + a, 3 * heads.ravel() + a]
        for k in range(3):
            rows.append(row_edges.ravel())
            cols.append(np.repeat(3 * n + 3 * np.arange(m) + k, 9))
        for k in range(3):
            rows += [row_frames.ravel(), row_frames.ravel()]
            cols += [np.repeat(3 * n + 3 * i + k, 9), np.repeat(3 * n + 3 * j + k, 9)]
        rows, cols = np.concatenate(rows), np.concatenate(cols)
        column_of = np.full(3 * n + 3 * m, -1, dtype=np.int64)
        column_of[free] = np.arange(len(free))
        self.keep = column_of[cols] >= 0
        face_w, edge_w = description.weights()
        self.row_scale = np.sqrt(np.concatenate([np.repeat(face_w, 9), np.repeat(edge_w, 9)]))
        self.scale = self.row_scale[rows[self.keep]]
        self.shape = (9 * m + 9 * e, len(free))
        kept = int(np.count_nonzero(self.keep))
        order = coo_matrix((np.arange(1, kept + 1, dtype=np.float64), (rows[self.keep], column_of[cols[self.keep]])),
                           shape=self.shape).tocsc()
        if order.nnz != kept:  # (entries never repeat; if they did, the sums would not be a permutation)
            raise AssertionError("the Gauss–Newton Jacobian has repeated entries")
        order.sort_indices()
        self.order = order.data.astype(np.int64) - 1
        self.indices, self.indptr = order.indices, order.indptr
        self.unit = np.ones(3 * m)
        self.generators = _skew(np.eye(3))  # [e_k]×
        self.i, self.j = i, j

    def system(self, x, r, description, tails, heads, d) -> tuple[np.ndarray, csc_matrix]:
        """Residuals (weighted) and the Jacobian on the free columns at (x, R)."""
        m = len(r)
        residual_edges, residual_frames = _residuals(description, x, r, (tails, heads, d))  # (m, 3, 3), (E, 3, 3)
        vals = [self.unit, -self.unit] * 3
        # ∂/∂δ of −R (I + [δ]×) D = −R (δ × D) = R [D]× δ
        block = np.einsum("mab,mebc->meac", r, _skew(d.reshape(-1, 3)).reshape(m, 3, 3, 3))  # (m, e, a, k)
        vals += [block[:, :, :, k].ravel() for k in range(3)]
        for k in range(3):
            vals += [(r[self.i] @ self.generators[k]).ravel(),
                     -(r[self.j] @ self.generators[k] @ description.rotation).ravel()]
        data = (np.concatenate(vals)[self.keep] * self.scale)[self.order]
        jacobian = csc_matrix((data, self.indices, self.indptr), shape=self.shape)
        return np.concatenate([residual_edges.ravel(), residual_frames.ravel()]) * self.row_scale, jacobian


def _gauss_newton(description, x, r, fixed_vertex, fixed_face, max_steps=200, tolerance=1e-10,
                  cg_iterations=5, cg_tolerance=0.1):
    """Levenberg–Marquardt on the log-domain energy (sparse normal equations, the gauge held).

    Each step solves the damped normal equations of the current Jacobian by conjugate gradients to
    ``cg_tolerance`` of the right-hand side (an inexact Levenberg–Marquardt step; the ratio test below
    judges it like any other), preconditioned by the last factorisation of them (SuperLU); a fresh
    factorisation is made only when that no longer gets there within ``cg_iterations`` (the matrix has
    moved on, or the damping changed much). A factorisation costs about thirty preconditioned iterations.
    On the 938-vertex TomTec frame this took a case from 140 steps and 19 factorisations (every 8th step
    factorised afresh, stale chord steps between) to 33 steps and 10 factorisations. Nielsen's damping update
    from the ratio of the actual to the predicted decrease; the iterations stop when the energy decreases
    by less than ``tolerance`` of itself.
    """
    tails, heads, d = _edge_vectors(description)
    n, m = len(x), len(r)
    held = np.r_[3 * fixed_vertex + np.arange(3), 3 * n + 3 * fixed_face + np.arange(3)]
    free = np.setdiff1d(np.arange(3 * n + 3 * m), held)
    diagonal = (np.arange(len(free)),) * 2
    value = energy(description, x, r, (tails, heads, d))
    face_w, _ = description.weights()
    exact = 1e-20 * float(np.einsum("m,mea,mea->", face_w, d, d))  # a misfit of 1e-10 of the edge lengths
    damping, growth, steps, lu = 1e-3, 2.0, 0, None
    pattern = _JacobianPattern(description, tails, heads, n, free)
    column = np.repeat(np.arange(len(free)), np.diff(pattern.indptr))  # each stored entry's column
    while steps < max_steps and value > exact:
        residual, jf = pattern.system(x, r, description, tails, heads, d)
        gradient = jf.T @ residual
        scale = damping * (np.bincount(column, weights=jf.data ** 2, minlength=len(free)) + 1e-12)
        s_free = None
        if lu is not None:  # the last factorisation as preconditioner
            s_free = _preconditioned_cg(lambda v, jf=jf, scale=scale: jf.T @ (jf @ v) + scale * v, -gradient,
                                        lu.solve, cg_tolerance, cg_iterations)
        if s_free is None:
            normal = (jf.T @ jf).tocsc()
            damped = normal + coo_matrix((scale, diagonal), shape=normal.shape)
            lu = splu(damped.tocsc(), permc_spec="MMD_AT_PLUS_A", diag_pivot_thresh=0.0,
                      options={"SymmetricMode": True})
            s_free = -lu.solve(gradient)
        steps += 1
        js = jf @ s_free
        predicted = -(gradient @ s_free) - 0.5 * (js @ js)  # the linear model's decrease (half-energy units)
        if 2 * predicted <= tolerance * value:  # the model foresees no real decrease: converged
            break
        step = np.zeros(3 * n + 3 * m)
        step[free] = s_free
        x_new = x + step[:3 * n].reshape(n, 3)
        r_new = r @ rotation_exp(step[3 * n:].reshape(m, 3))
        new_value = energy(description, x_new, r_new, (tails, heads, d))
        ratio = (value - new_value) / (2 * predicted) if predicted > 0 else -1.0
        if ratio > 0:
            decrease = value - new_value
            x, r, value = x_new, r_new, new_value
            damping *= max(1 / 3, 1 - (2 * ratio - 1) ** 3)
            growth = 2.0
            if decrease <= tolerance * max(value, 1e-300):
                break
        else:
            damping *= growth
            growth *= 2.0
            if damping > 1e12:
                break
    return x, r, value, steps


def _preconditioned_cg(apply, b: np.ndarray, precondition, tolerance: float, most: int) -> np.ndarray | None:
    """x with |apply(x) - b| <= tolerance |b| by conjugate gradients (symmetric positive definite), or None
    if ``most`` iterations do not get there."""
    x = precondition(b)
    residual = b - apply(x)
    goal = tolerance * np.linalg.norm(b)
    z = precondition(residual)
    direction, rz = z, residual @ z
    for _ in range(most):
        if np.linalg.norm(residual) <= goal:
            return x
        a_direction = apply(direction)
        alpha = rz / (direction @ a_direction)
        x = x + alpha * direction
        residual = residual - alpha * a_direction
        z = precondition(residual)
        rz, previous = residual @ z, rz
        direction = z + (rz / previous) * direction
    return x if np.linalg.norm(residual) <= goal else None


def reconstruct_log(description: LocalDescription, reference_mm: np.ndarray, anchor_face: int = 0,
                    start: str | Reconstruction = "reference", polish_iterations: int = 0,
                    tolerance: float = 1e-8) -> Reconstruction:
    """Minimise the energy with every frame a rotation exp([v_t]×).

    Gauss–Newton steps (Levenberg–Marquardt damped, each a sparse linear solve like the linear variant's)
    on the rotation update R exp([δ]×) do the bulk; L-BFGS with the analytic gradient (Gallego & Yezzi)
    can then polish. L-BFGS alone needs thousands of iterations on
    this stiff problem (5,000 did not converge on a 1.5k-vertex phantom, 33 s); Gauss–Newton takes tens
    of steps (4 s there).

    Parameters
    ----------
    description : LocalDescription
        What to rebuild.
    reference_mm : (n, 3) float array
        A surface with the same faces: the gauge (as :func:`reconstruct_linear`) and the 'reference' start.
    anchor_face : int
        The face whose first vertex and frame are held.
    start : 'reference', 'linear' or Reconstruction
        The starting point: the reference mesh and its face frames, the linear solution with frames
        projected to the nearest rotations, or a previous solution (a warm start).
    polish_iterations : int
        L-BFGS iterations after Gauss–Newton (0: none).
    tolerance : float
        Relative energy decrease at which the iterations stop.

    Returns
    -------
    Reconstruction
        ``iterations`` counts Gauss–Newton steps plus L-BFGS iterations.

    Raises
    ------
    SurfaceError
        More than :data:`VERTEX_LIMIT` vertices.

    Examples
    --------
    >>> from rv_parcellation.core.inputs.phantom import make_phantom
    >>> p = make_phantom(resolution=16)
    >>> from rv_parcellation.core.mesh.volume import enclosed_volume_ml
    >>> from rv_parcellation.core.remodelling.local_description import describe
    >>> grown = reconstruct_log(describe(1.1 * p.ed_vertices_mm, p.faces), p.ed_vertices_mm)
    >>> ratio = enclosed_volume_ml(grown.vertices_mm, p.faces) / enclosed_volume_ml(p.ed_vertices_mm, p.faces)
    >>> round(ratio, 4)                                          # every length 1.1 times: the volume 1.1³ times
    1.331
    """
    clock = time.perf_counter()
    reference_mm = np.asarray(reference_mm, dtype=np.float64)
    if isinstance(start, Reconstruction):
        x0, r0 = start.vertices_mm, nearest_rotation(start.frames)
    elif start == "linear":
        linear = reconstruct_linear(description, reference_mm, anchor_face)
        x0, r0 = linear.vertices_mm, nearest_rotation(linear.frames)
    elif start == "reference":
        x0, r0 = reference_mm, face_frames(reference_mm, description.faces)
    else:
        raise OptionError(f"start {start!r}: use 'reference', 'linear' or a Reconstruction")
    vertex, frame = _anchor(description, reference_mm, anchor_face)
    x0, r0 = x0.copy(), r0.copy()
    x0[vertex], r0[anchor_face] = reference_mm[vertex], frame
    if len(x0) > VERTEX_LIMIT:
        raise SurfaceError(f"the surface has {len(x0)} vertices: the log-domain reconstruction is limited to "
                           f"{VERTEX_LIMIT} (its sparse factorisation grows faster than the mesh: about 1 GB at 6k "
                           "vertices); decimate or remesh the surface first, or use --method linear")
    x, r, value, steps = _gauss_newton(description, x0, r0, vertex, anchor_face, tolerance=tolerance)
    iterations = steps
    if polish_iterations > 0:
        n = len(x)
        tails, heads, d = _edge_vectors(description)
        result = minimize(_log_energy_and_gradient, np.concatenate([x.ravel(), rotation_log(r).ravel()]), jac=True,
                          method="L-BFGS-B", args=(description, tails, heads, d, vertex, anchor_face, n),
                          options={"maxiter": polish_iterations, "ftol": tolerance, "gtol": 1e-10, "maxcor": 20})
        if result.fun <= value:
            x, r, value = result.x[:3 * n].reshape(n, 3), rotation_exp(result.x[3 * n:].reshape(-1, 3)), result.fun
        iterations += int(result.nit)
    return Reconstruction(x, r, float(value), iterations, time.perf_counter() - clock, "log")

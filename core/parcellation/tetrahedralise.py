"""Step 2 (paper §2.1): tetrahedral mesh of the cavity enclosed by the surface (fTetWild)."""
from __future__ import annotations

import os
import sys
import tempfile
import threading
from contextlib import contextmanager
from dataclasses import dataclass, field

import numpy as np

from ..errors import MeshingError, quoted
from ..mesh.topology import compact, tetrahedra_boundary
from ..mesh.volume import MM3_PER_ML, tetra_volumes_mm3
from .mesh_settings import (  # noqa: F401  (re-exported: the settings are used from here too)
    BEAT_MESH,
    CONVERGED_MESH,
    DEFAULT_MESH,
    POOR_TRIANGLES,
    REFINED_REFERENCE_MESH,
    SURFACE_MESH,
    MeshSettings,
)


@dataclass
class TetCache:
    """What depends on a mesh's tetrahedra only, worked out once and shared by its copies on other points
    (a mesh carried to other frames).

    Attributes
    ----------
    boundary_nodes : (b,) int64 array or None
        The points on the boundary surface (:meth:`VolumeMesh.boundary_nodes`).
    stiffness : P1Stiffness or None
        The stiffness assembler (:func:`.harmonic.stiffness_matrix`).
    ed_volumes_mm3 : (t,) float64 array or None
        The tetrahedra's volumes on the ED surface (a refinement's finest level, :mod:`.mesh_motion`).
    """

    boundary_nodes: np.ndarray | None = None
    stiffness: object | None = None
    ed_volumes_mm3: np.ndarray | None = None


@dataclass(frozen=True)
class VolumeMesh:
    """Tetrahedral mesh of a cavity.

    Attributes
    ----------
    points_mm : (k, 3) float64 array
        Points (mm).
    tets : (t, 4) int64 array
        0-based point indices of each tetrahedron, positively oriented (see
        :func:`.volume.tetra_volumes_mm3`).
    cache : TetCache
        What depends on the tetrahedra only, shared by the copies :meth:`with_points` makes.
    """

    points_mm: np.ndarray
    tets: np.ndarray
    cache: TetCache = field(default_factory=TetCache, repr=False, compare=False)

    @property
    def volume_ml(self) -> float:
        """Volume of the mesh (ml): the sum of its tetrahedra's signed volumes."""
        return float(tetra_volumes_mm3(self.points_mm, self.tets).sum() / MM3_PER_ML)

    def boundary_faces(self) -> np.ndarray:
        """Triangles that belong to one tetrahedron only, oriented outward.

        Returns
        -------
        (f, 3) int64 array
            0-based point indices of the boundary triangles, normals pointing out of the mesh.
        """
        return tetrahedra_boundary(self.tets)

    def boundary_nodes(self) -> np.ndarray:
        """Indices of the points on the boundary surface.

        Returns
        -------
        (b,) int64 array
            Sorted, distinct 0-based point indices used by :meth:`boundary_faces`.
        """
        if self.cache.boundary_nodes is None:
            self.cache.boundary_nodes = np.unique(self.boundary_faces())
        return self.cache.boundary_nodes

    def with_points(self, points_mm: np.ndarray) -> "VolumeMesh":
        """The same tetrahedra on other points (k, 3) in mm (a moved copy; it shares :attr:`cache`)."""
        return VolumeMesh(np.asarray(points_mm, dtype=np.float64), self.tets, self.cache)

    def transformed(self, matrix: np.ndarray, offset_mm=(0.0, 0.0, 0.0)) -> "VolumeMesh":
        """This mesh with points x -> matrix @ x + offset (orientation kept positive).

        Parameters
        ----------
        matrix : (3, 3) float array
            Linear part; when its determinant is not positive (a reflection) two vertices of every
            tetrahedron are swapped.
        offset_mm : (3,) float array
            Translation (mm).

        Returns
        -------
        VolumeMesh
            Points (k, 3) float64 (mm) and tetrahedra (t, 4), in the same numbering.
        """
        points = self.points_mm @ np.asarray(matrix, dtype=np.float64).T + np.asarray(offset_mm)
        tets = self.tets if np.linalg.det(matrix) > 0 else self.tets[:, [1, 0, 2, 3]]
        return VolumeMesh(points, tets)


_CWD_LOCK = threading.Lock()
MAX_TETRAHEDRA = 3_000_000
"""Uniform refinement stops before the mesh would exceed this many tetrahedra (memory)."""


@contextmanager
def _signal_handlers_kept():
    """Put this process's SIGINT and SIGTERM handlers back after native code replaced them.

    fTetWild's geometry library installs its own handlers when it starts (once per process); under them
    Ctrl-C ends the process at once, leaving staging folders behind and no word said.
    """
    import signal

    main = threading.current_thread() is threading.main_thread()  # only the main thread may set handlers
    kinds = [getattr(signal, name) for name in ("SIGINT", "SIGTERM") if hasattr(signal, name)]
    saved = {kind: signal.getsignal(kind) for kind in kinds} if main else {}
    try:
        yield
    finally:
        for kind, handler in saved.items():
            if handler is not None:
                signal.signal(kind, handler)


@contextmanager
def _quiet_stdout():
    """Native code's prints to file descriptor 1 go nowhere."""
    if sys.stdout is not None:  # None in a GUI process without a console (Blender on Windows)
        sys.stdout.flush()
    try:
        saved = os.dup(1)
    except OSError:  # no standard output to silence
        yield
        return
    try:
        with open(os.devnull, "w") as null:
            os.dup2(null.fileno(), 1)
        yield
    finally:
        os.dup2(saved, 1)
        os.close(saved)


_STARTED = []


def _ftetwild():
    """pytetwild, its library started once with this process's signal handlers kept (3 ms).

    Starting it on a CSG file that does not exist makes it install its handlers and fail at once; the
    handlers are then put back, and later calls do not install them again (measured with pytetwild
    0.2.3), so Ctrl-C during a meshing is taken when the meshing returns.
    """
    import pytetwild

    if not _STARTED:
        with _signal_handlers_kept(), _quiet_stdout():
            try:
                pytetwild.tetrahedralize_csg(os.path.join(tempfile.gettempdir(), f"rvparc-none-{os.getpid()}.json"))
            except (RuntimeError, TypeError, ValueError, AttributeError):
                pass
        _STARTED.append(True)
    return pytetwild


def _run_ftetwild(vertices: np.ndarray, triangles: np.ndarray, options: dict) -> tuple[np.ndarray, np.ndarray]:
    """fTetWild's points (k, 3) and tetrahedra (t, 4), compacted and positively oriented; MeshingError."""
    pytetwild = _ftetwild()
    with _signal_handlers_kept():
        try:
            points, tets = _in_scratch_folder(lambda: pytetwild.tetrahedralize(vertices, triangles, **options))
        except RuntimeError as error:  # fTetWild's own failures come back as RuntimeError
            raise MeshingError(f"fTetWild could not tetrahedralise the surface ({quoted(error)}): check that it is "
                               "closed and does not intersect itself") from error
    tets = np.asarray(tets, dtype=np.int64).reshape(-1, 4)
    if len(tets) == 0:
        raise MeshingError("fTetWild produced no tetrahedra: is the surface closed and does it enclose a volume?")
    used, tets = compact(tets)
    points = np.asarray(points, dtype=np.float64)[used]
    # fTetWild orients all tetrahedra alike; flip them all, never one by one: the sign of a sliver's
    # rounded volume says nothing about its orientation.
    if tetra_volumes_mm3(points, tets).sum() < 0:
        tets = tets[:, [1, 0, 2, 3]]
    return points, tets


class _KeptMeshes:
    """fTetWild's last meshes in this process, by surface and options: the same surface meshed again with
    the same settings (Parcellate run again on an unchanged object, a test's or a script's repeats) gets
    the same tetrahedra at once, not another run (0.5-20 s) whose mesh, fTetWild not being deterministic,
    would differ by up to 0.002% in its regional volumes. At most ``COUNT`` meshes and
    ``TETRAHEDRA`` tetrahedra in all (about 40 MB); callers get copies."""

    COUNT = 32
    TETRAHEDRA = 1_000_000

    def __init__(self) -> None:
        self._meshes: dict[bytes, tuple[np.ndarray, np.ndarray]] = {}  # oldest first
        self._lock = threading.Lock()

    @staticmethod
    def key(vertices: np.ndarray, triangles: np.ndarray, options: dict) -> bytes:
        import hashlib

        digest = hashlib.sha256(repr(sorted(options.items())).encode())
        for array in (vertices, triangles):
            digest.update(repr(array.shape).encode())
            digest.update(array.tobytes())
        return digest.digest()

    def get(self, key: bytes) -> tuple[np.ndarray, np.ndarray] | None:
        with self._lock:
            kept = self._meshes.pop(key, None)
            if kept is None:
                return None
            self._meshes[key] = kept  # the most recent now
        return kept[0].copy(), kept[1].copy()

    def put(self, key: bytes, points: np.ndarray, tets: np.ndarray) -> None:
        if len(tets) > self.TETRAHEDRA:
            return
        with self._lock:
            self._meshes.pop(key, None)
            self._meshes[key] = (points.copy(), tets.copy())
            while (len(self._meshes) > self.COUNT
                   or sum(len(t) for _, t in self._meshes.values()) > self.TETRAHEDRA):
                del self._meshes[next(iter(self._meshes))]

    def clear(self) -> None:
        with self._lock:
            self._meshes.clear()


_MESHED = _KeptMeshes()


def forget_meshes() -> None:
    """Drop the meshes :func:`tetrahedralise` keeps, so that the next call runs fTetWild again (an
    independent mesh of the same surface: a reference, a measure of fTetWild's spread)."""
    _MESHED.clear()


def _own_working_folder() -> bool:
    """Give the calling thread a working folder of its own (Linux ``unshare(CLONE_FS)``); False elsewhere."""
    if not sys.platform.startswith("linux"):
        return False
    import ctypes

    try:
        return ctypes.CDLL(None, use_errno=True).unshare(0x00000200) == 0  # CLONE_FS; refused under some sandboxes
    except (OSError, AttributeError):
        return False


def _in_scratch_folder(call):
    """``call()`` run in a temporary working folder: fTetWild writes '__tracked_surface.stl' into the current one.

    On Linux the call runs in a thread with a working folder of its own, so the process's (every other
    thread's relative paths, Blender's) never moves. Where a thread cannot have one (macOS, Windows, a
    sandbox that refuses ``unshare``) the process's folder is changed for the call, under a lock, and put back.
    """
    with tempfile.TemporaryDirectory(prefix="rvparc-tetwild-") as scratch:
        outcome: dict = {}

        def in_own_folder():
            if not _own_working_folder():
                outcome["shared"] = True
                return
            os.chdir(scratch)
            try:
                outcome["value"] = call()
            except BaseException as error:  # handed to the caller's thread below
                outcome["error"] = error

        worker = threading.Thread(target=in_own_folder, name="rvparc-ftetwild", daemon=True)
        worker.start()
        worker.join()
        if "error" in outcome:
            raise outcome["error"]
        if "shared" not in outcome:
            return outcome["value"]
        with _CWD_LOCK:
            previous = os.getcwd()
            os.chdir(scratch)
            try:
                return call()
            finally:
                os.chdir(previous)


def median_triangle_aspect(vertices_mm: np.ndarray, faces: np.ndarray) -> float:
    """Median over the faces of longest edge² / (area · 4/√3): 1 for equilateral triangles."""
    t = np.asarray(vertices_mm, dtype=np.float64)[np.asarray(faces)]
    longest = (np.linalg.norm(t - np.roll(t, -1, axis=1), axis=2) ** 2).max(axis=1)
    area = 0.5 * np.linalg.norm(np.cross(t[:, 1] - t[:, 0], t[:, 2] - t[:, 0]), axis=1)
    return float(np.median(longest / np.maximum(area * 4.0 / np.sqrt(3.0), 1e-300)))


def mean_edge_mm(mesh: "VolumeMesh") -> float:
    """Mean length (mm) of the tetrahedra's edges (each edge counted once per tetrahedron)."""
    p, t = mesh.points_mm, mesh.tets
    return float(np.linalg.norm(p[t[:, [0, 0, 0, 1, 1, 2]]] - p[t[:, [1, 2, 3, 2, 3, 3]]], axis=2).mean())


def tetrahedralise(vertices_mm: np.ndarray, faces: np.ndarray, settings: MeshSettings = DEFAULT_MESH) -> VolumeMesh:
    """fTetWild tetrahedra of the volume enclosed by a closed surface.

    fTetWild does not keep the input vertices. Its surface simplification is off: on finely subdivided
    surfaces it takes minutes (158 s of 171 s on a 40k-vertex surface) and it is slower on 1k-vertex ones
    too. It runs in a temporary working folder of its own thread (it writes a scratch file into the current
    one; :func:`_in_scratch_folder`), so the process's working folder stays where it is. The same surface
    with the same settings is meshed once per process (:class:`_KeptMeshes`; :func:`forget_meshes`).

    Parameters
    ----------
    vertices_mm : (n, 3) float array
        Vertices of the closed surface (mm).
    faces : (m, 3) int array
        Triangles, 0-based.
    settings : MeshSettings
        Optimisation, refinement, edge lengths and envelope (default :data:`DEFAULT_MESH`).

    Returns
    -------
    VolumeMesh
        Points (k, 3) float64 (mm), only those the tetrahedra use, and tetrahedra (t, 4) int64, all
        flipped together if needed so that their total volume is positive.

    Raises
    ------
    MeshingError
        fTetWild fails on the surface, or makes no tetrahedra.
    """
    vertices = np.ascontiguousarray(vertices_mm, dtype=np.float64)
    triangles = np.ascontiguousarray(faces, dtype=np.int32)
    optimize = settings.optimize
    if optimize is None:
        optimize = median_triangle_aspect(vertices, triangles) > POOR_TRIANGLES
    options = dict(edge_length_fac=settings.edge_length_fraction, epsilon=settings.envelope_fraction,
                   optimize=bool(optimize), stop_energy=settings.stop_energy, num_opt_iter=settings.max_iterations,
                   num_threads=settings.threads, simplify=False, quiet=True)
    key = _MESHED.key(vertices, triangles, options)
    kept = _MESHED.get(key)
    if kept is not None:
        points, tets = kept
    else:
        points, tets = _run_ftetwild(vertices, triangles, options)
        _MESHED.put(key, points, tets)
    mesh = VolumeMesh(points, tets)
    if settings.max_edge_fraction is not None:
        v = np.asarray(vertices_mm, dtype=np.float64)
        target_mm = settings.max_edge_fraction * float(np.linalg.norm(v.max(axis=0) - v.min(axis=0)))
        while mean_edge_mm(mesh) > target_mm and 8 * len(mesh.tets) <= MAX_TETRAHEDRA:
            mesh = refine_tetrahedra(mesh)
    return mesh


# Uniform ("red") refinement: local edges, the four corner tetrahedra and, per choice of the interior
# octahedron's diagonal, the four tetrahedra around it (the equator as a cycle of edge midpoints).
_TET_EDGES = ((0, 1), (0, 2), (0, 3), (1, 2), (1, 3), (2, 3))
_MID = {edge: 4 + k for k, edge in enumerate(_TET_EDGES)}  # local labels: corners 0-3, midpoints 4-9
_CORNER_CHILDREN = [[0, _MID[0, 1], _MID[0, 2], _MID[0, 3]], [_MID[0, 1], 1, _MID[1, 2], _MID[1, 3]],
                    [_MID[0, 2], _MID[1, 2], 2, _MID[2, 3]], [_MID[0, 3], _MID[1, 3], _MID[2, 3], 3]]
_DIAGONALS = {((0, 1), (2, 3)): ((0, 2), (0, 3), (1, 3), (1, 2)),
              ((0, 2), (1, 3)): ((0, 1), (0, 3), (2, 3), (1, 2)),
              ((0, 3), (1, 2)): ((0, 1), (0, 2), (2, 3), (1, 3))}


def _child_patterns() -> np.ndarray:
    """(3, 8, 4) local labels of the 8 children for each octahedron diagonal, positively oriented."""
    reference = np.zeros((10, 3))
    reference[1:4] = np.eye(3)
    for (i, j), k in _MID.items():
        reference[k] = (reference[i] + reference[j]) / 2
    patterns = []
    for (a, b), ring in _DIAGONALS.items():
        ring = [_MID[e] for e in ring]
        children = _CORNER_CHILDREN + [[_MID[a], _MID[b], ring[i], ring[(i + 1) % 4]] for i in range(4)]
        children = np.array(children)
        flip = tetra_volumes_mm3(reference, children) < 0
        children[flip] = children[flip][:, [1, 0, 2, 3]]
        patterns.append(children)
    return np.array(patterns)


_CHILD_PATTERNS = _child_patterns()


@dataclass(frozen=True)
class TetRefinement:
    """One uniform refinement of a tetrahedral mesh, its choices fixed: the same children for any points.

    :func:`refine_tetrahedra` picks each octahedron's shortest diagonal on the points it is given; a mesh
    carried over a beat must keep one topology, so the choice is made once (on ED) and replayed on every
    frame. The children of a tetrahedron are then affine images of the parent's own split, so they keep
    its orientation: a carried mesh refined after it has moved inverts nothing its parent did not (as long
    as no new point is moved off its edge's midpoint).

    Attributes
    ----------
    edge_ends : (e, 2) int64 array
        The two parent points of each new (midpoint) point; new point j is ``k + j``.
    tets : (8t, 4) int64 array
        The children, positively oriented where the parent is.
    cache : TetCache
        Shared by every mesh :meth:`apply` makes (the stiffness assembler, the boundary points).
    """

    edge_ends: np.ndarray
    tets: np.ndarray
    cache: TetCache = field(default_factory=TetCache, repr=False, compare=False)

    def apply(self, points_mm: np.ndarray) -> VolumeMesh:
        """The refined mesh of the parent's points (k, 3) in mm: k + e points, the midpoints appended."""
        p = np.asarray(points_mm, dtype=np.float64)
        midpoints = 0.5 * (p[self.edge_ends[:, 0]] + p[self.edge_ends[:, 1]])
        return VolumeMesh(np.vstack([p, midpoints]), self.tets, self.cache)


def refinement_of(mesh: VolumeMesh) -> TetRefinement:
    """Each tetrahedron split into 8 at its edge midpoints (conforming), the interior octahedron along
    its shortest diagonal on ``mesh``'s points (see :class:`TetRefinement`).

    Parameters
    ----------
    mesh : VolumeMesh
        Points (k, 3) in mm and tetrahedra (t, 4).

    Returns
    -------
    TetRefinement
    """
    p, t = mesh.points_mm, mesh.tets
    ends = np.array(_TET_EDGES)
    a, b = t[:, ends[:, 0]].ravel(), t[:, ends[:, 1]].ravel()  # (6t,)
    keys, first, inverse = np.unique(np.minimum(a, b) * len(p) + np.maximum(a, b), return_index=True,
                                     return_inverse=True)
    local = np.concatenate([t, len(p) + inverse.reshape(-1, 6)], axis=1)  # (t, 10): corners, midpoints
    midpoints = (p[a[first]] + p[b[first]]) / 2
    diagonal_mm = np.stack([np.linalg.norm(midpoints[inverse.reshape(-1, 6)[:, i]] -
                                           midpoints[inverse.reshape(-1, 6)[:, j]], axis=1)
                            for i, j in ((0, 5), (1, 4), (2, 3))], axis=1)
    choice = np.argmin(diagonal_mm, axis=1)
    children = np.take_along_axis(local, _CHILD_PATTERNS[choice].reshape(len(t), -1), axis=1)
    return TetRefinement(np.stack([a[first], b[first]], axis=1), children.reshape(-1, 4))


def refine_tetrahedra(mesh: VolumeMesh) -> VolumeMesh:
    """Each tetrahedron split into 8 at its edge midpoints (shared between neighbours: conforming).

    The interior octahedron is split along its shortest diagonal. Children of a positively oriented
    tetrahedron are positively oriented (read off a reference tetrahedron, not off rounded volumes), and
    the mesh's volume and boundary surface are unchanged. ``mesh`` (k points (mm), t tetrahedra) gives
    k + (number of edges) points, the midpoints appended, and 8t tetrahedra (:func:`refinement_of`).
    """
    refined = refinement_of(mesh).apply(mesh.points_mm)
    return VolumeMesh(refined.points_mm, refined.tets)

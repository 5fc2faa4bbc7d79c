"""How the cavity is meshed: the settings of fTetWild and of the refinement, and the named choices.

Kept apart from :mod:`.tetrahedralise` (which needs numpy and fTetWild) so that the command line can
show the defaults in its help without loading either.
"""
from __future__ import annotations

from dataclasses import dataclass, replace

__all__ = ["MeshSettings", "POOR_TRIANGLES", "DEFAULT_MESH", "CONVERGED_MESH", "REFINED_REFERENCE_MESH",
           "BEAT_MESH", "SURFACE_MESH", "EDGE_LENGTH_RANGE", "beat_mesh"]


@dataclass(frozen=True)
class MeshSettings:
    """How the cavity is meshed: fTetWild, then uniform refinement to a target edge length.

    fTetWild's quality optimisation costs time in proportion to the density of the input surface (28 s
    on an 11k-face surface, against 1.3 s on TomTec's 1.9k faces) and is not needed where the input's
    triangles are well shaped: its unoptimised mesh follows the surface and is accurate, if coarse.
    So by default it optimises only when the input's triangles are poor (median aspect ratio above
    :data:`POOR_TRIANGLES`), and any mesh coarser than the target is then split uniformly
    (:func:`.tetrahedralise.refine_tetrahedra`, each tetrahedron into 8), which costs little.

    Attributes
    ----------
    max_edge_fraction : float or None
        Target mean edge length of the final mesh, as a fraction of the surface's bounding-box diagonal;
        the mesh is refined uniformly until it is reached. None: never refine.
    optimize : bool or None
        Run fTetWild's optimisation: True, False, or None to decide from the input's triangles.
    edge_length_fraction : float
        fTetWild's own target edge length (fraction of the diagonal); it acts only when optimising.
    envelope_fraction : float
        How far (fraction of the diagonal) the mesh boundary may lie from the surface.
    stop_energy : float
        The optimisation stops once the worst conformal AMIPS energy is below this (fTetWild's default
        is 10; 1 is a regular tetrahedron).
    max_iterations : int
        At most this many optimisation passes (fTetWild's default is 80).
    threads : int
        Threads fTetWild may use; 0 = all cores.
    """

    max_edge_fraction: float | None = 0.035
    optimize: bool | None = None
    edge_length_fraction: float = 0.05
    envelope_fraction: float = 1e-3
    stop_energy: float = 100.0
    max_iterations: int = 1
    threads: int = 0

    def finer(self, factor: float = 0.5) -> "MeshSettings":
        """The same settings with the target edge length times ``factor`` (a convergence check)."""
        target = self.max_edge_fraction if self.max_edge_fraction is not None else self.edge_length_fraction
        return replace(self, max_edge_fraction=target * factor)


POOR_TRIANGLES = 3.0
"""Median triangle aspect ratio (longest edge² / (area·4/√3); 1 for equilateral) above which fTetWild
optimises by default. Measured: TomTec frames 2.0-2.3, phantoms 1.3-1.5, an anisotropically refined
phantom 3.6 (where the unoptimised mesh was 0.35-0.54% off the converged volumes)."""


DEFAULT_MESH = MeshSettings()
"""The default (see the README's accuracy table for why)."""


CONVERGED_MESH = MeshSettings(max_edge_fraction=None, optimize=True, edge_length_fraction=0.0125, stop_energy=10.0,
                              max_iterations=80)
"""The reference of the accuracy target: a quarter of fTetWild's default edge length, fully optimised."""


REFINED_REFERENCE_MESH = MeshSettings(max_edge_fraction=0.015, optimize=True, edge_length_fraction=0.025,
                                      stop_energy=10.0, max_iterations=80)
"""A cheaper reference of the same density: half the edge length, fully optimised, refined once (within
0.11% of :data:`CONVERGED_MESH` on the shared TomTec frames and the phantom, in a third of the time)."""


BEAT_MESH = MeshSettings(max_edge_fraction=None, optimize=True, stop_energy=30.0, max_iterations=10)
"""The coarse volume mesh a beat is carried on (:mod:`.cycle`) where :data:`SURFACE_MESH`'s one pass would
fold on some frame (``cycle._ed_mesh`` tries that first): fTetWild's optimisation, ten passes at most,
stopping at a worst conformal AMIPS energy of 30; not refined here (the beat refines it after moving it to
each frame). Measured on 20 real TomTec beats: the unoptimised mesh turns over tetrahedra on most frames of
every beat; this one on no frame of 15 beats, and a few tetrahedra on 1-9 frames of the other 5 (README,
*Real beats*)."""


EDGE_LENGTH_RANGE = (0.002, 0.5)
"""The edge lengths a beat's mesh may be asked for (fractions of the bounding-box diagonal)."""


def beat_mesh(edge_length_fraction: float) -> MeshSettings:
    """:data:`BEAT_MESH` with fTetWild's edge length ``edge_length_fraction`` of the surface's bounding-box
    diagonal (``rvparc cycle --edge-length``; Blender's preference *Mesh Edge Length*); the mesh is then
    refined until the estimated regional error is below the target, as always. OptionError outside
    :data:`EDGE_LENGTH_RANGE`."""
    from ..errors import OptionError

    low, high = EDGE_LENGTH_RANGE
    if not low <= edge_length_fraction <= high:
        raise OptionError(f"the edge length {edge_length_fraction:g} is not a fraction of the diagonal between {low:g} "
                          f"and {high:g}")
    return replace(BEAT_MESH, edge_length_fraction=float(edge_length_fraction))


SURFACE_MESH = MeshSettings(max_edge_fraction=None, optimize=True, stop_energy=100.0, max_iterations=1)
"""The coarse mesh of one surface parcellated on its own (:func:`.cycle.parcellate_surface`), and the first
try of a beat's: one pass of fTetWild's optimisation (on 84 of 90 real TomTec beats it carries to every
frame within :data:`.cycle.FOLDS_TOLERATED`). Measured on three real TomTec ED frames
against the references of *Real beats*: 1.7-1.8 s and regional errors of 0.004-0.028%, where the beat's
ten passes took 3.3-5.2 s for 0.022-0.053%; the estimate bounded the error on both."""

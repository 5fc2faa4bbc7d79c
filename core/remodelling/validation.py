"""The paper's validation (§3.6; METHOD.md §8): remodel a reference by each case and score the result.

Two figures per case:

- **strain reconstruction** (local cases): the strain obtained between the reference and the remodelled
  surface (:mod:`.strain`, small strain U − I, the component along the case's direction) against the one
  imposed: mean |ε_obtained − ε_imposed| over the myocardial faces, and that relative to the largest
  imposed strain (%);
- **parcellation accuracy**: acc = 1 − Σ_k |ΔV_k − ΔV_k^expected| / (2 ΔV_total) (%), ΔV_k the change of
  region k's volume with the remodelled surface parcellated on its own (landmarks by vertex index, as the
  topology is the same; geodesic distances recomputed; a fresh volume mesh), ΔV_total their sum; the
  expected change is all in the remodelled region for local cases, in proportion to the reference's
  regional volumes for global ones;
- the same accuracy for the **registration** approach (the paper's second column): the reference's
  surface distances carried to the remodelled surface by vertex correspondence (same topology) instead
  of recomputed, on the same volume mesh.

With ``remesh_mm`` (the paper's main table: "the remodelled and original surfaces are meshed
independently") the reference and each remodelled surface are remeshed isotropically (:mod:`.remesh`,
each on its own) before they are parcellated: the landmarks are carried to them by closest point, and
the registration column takes the reference's distances at each new vertex's closest point on the
original reference surface (correspondence is lost; no alignment, as remodelling moves no landmark
far). The regional changes are then those between the two remeshed surfaces.
"""
from __future__ import annotations

import time
from collections.abc import Callable
from dataclasses import dataclass

import numpy as np

from ..errors import RVParcellationError
from ..landmarks import Landmarks
from ..mesh.closest_points import surface_values_at
from ..parcellation.clipping import REGIONS
from ..parcellation.geodesics import SurfaceDistances
from ..parcellation.single_frame import parcellate
from ..parcellation.tetrahedralise import DEFAULT_MESH, MeshSettings
from ..progress import teller
from ..strain.anatomical_frame import AnatomicalFrame, anatomical_frame
from ..strain.surface_strain import strain_between
from .cases import RemodellingCase
from .growth import RemodelResult, remodel

__all__ = ["CaseOutcome", "strain_reconstruction_error", "parcellation_accuracy", "validate_cases",
           "ValidationReference", "validation_reference", "validate_case"]


@dataclass(frozen=True)
class CaseOutcome:
    """One validated case. Volumes in ml, strains dimensionless, accuracies and relative errors in %.

    ``error`` holds the one-line reason when the case could not be run (then the figures are None).
    """

    case: RemodellingCase
    result: RemodelResult | None
    delta_ml: dict | None
    expected_ml: dict | None
    accuracy_percent: float | None
    strain_error_mean: float | None
    strain_error_relative_percent: float | None
    max_imposed_strain: float | None
    seconds: float
    error: str | None = None
    registration_delta_ml: dict | None = None
    registration_accuracy_percent: float | None = None

    def document(self) -> dict:
        """The case's entry in validation.json."""
        r = self.result
        return {"accuracy_percent": self.accuracy_percent, "delta_ml": self.delta_ml, "expected_ml": self.expected_ml,
                "registration_accuracy_percent": self.registration_accuracy_percent,
                "registration_delta_ml": self.registration_delta_ml,
                "strain_error_mean": self.strain_error_mean,
                "strain_error_relative_percent": self.strain_error_relative_percent,
                "max_imposed_strain": self.max_imposed_strain, "lambda": r.scale if r else None,
                "target_ml": r.target_ml if r else None,
                "volume_before_ml": r.volume_before_ml if r else None,
                "volume_after_ml": r.volume_after_ml if r else None,
                "iterations": r.iterations if r else None, "seconds": self.seconds,
                "max_valve_stretch": r.max_valve_stretch if r else None,
                "paper": self.case.paper, "error": self.error}


def strain_reconstruction_error(reference_mm: np.ndarray, result: RemodelResult, faces: np.ndarray,
                                frame: AnatomicalFrame) -> tuple[float, float, float]:
    """(mean |ε_obtained − ε_imposed|, that relative to the largest |ε_imposed| in %, the largest |ε_imposed|).

    The obtained strain is the small strain along the case's direction (ε_ll or ε_cc), over the myocardial
    faces where both are defined; for a global scaling, ε_ll (isotropic). ``frame`` is the reference's
    anatomical frame.
    """
    components = strain_between(reference_mm, result.vertices_mm, faces, frame).components("small")
    obtained = components["circumferential" if result.case.direction == "circumferential" else "longitudinal"]
    ok = frame.myocardial & np.isfinite(obtained) & np.isfinite(result.imposed)
    largest = float(np.abs(result.imposed[ok]).max())
    error = float(np.abs(obtained[ok] - result.imposed[ok]).mean())
    return error, 100.0 * error / largest if largest > 0 else float("nan"), largest


def parcellation_accuracy(delta_ml: dict, reference_ml: dict, case: RemodellingCase) -> tuple[float, dict]:
    """(accuracy %, expected change per region in ml) for regional volume changes ``delta_ml``."""
    total = sum(delta_ml[r] for r in REGIONS)
    if case.expected_region == "proportional":
        whole = sum(reference_ml[r] for r in REGIONS)
        expected = {r: total * reference_ml[r] / whole for r in REGIONS}
    else:
        expected = {r: total if r == case.expected_region else 0.0 for r in REGIONS}
    miss = sum(abs(delta_ml[r] - expected[r]) for r in REGIONS)
    return 100.0 * (1.0 - miss / (2.0 * abs(total))) if total else float("nan"), expected


def _remodelled_surface(reference_mm, faces, landmarks, distances, remodelled_mm, remesh_mm):
    """((vertices, faces, landmarks) to parcellate, the reference's distances carried to those vertices).

    Without ``remesh_mm``, the remodelled surface itself (vertex correspondence); with it, its remeshing
    (landmarks by closest point on the remodelled surface, distances by closest point on the reference).
    """
    if remesh_mm is None:
        return (remodelled_mm, faces, landmarks), distances
    from ..mesh.remesh import remesh
    from ..reproducibility.landmark_transfer import transfer_landmarks

    new = remesh(remodelled_mm, faces, remesh_mm)
    carried = transfer_landmarks(landmarks, remodelled_mm, new.vertices_mm, faces, new.faces)
    values = surface_values_at(new.vertices_mm, reference_mm, faces, distances.as_columns())
    return (new.vertices_mm, new.faces, carried), SurfaceDistances(*values.T.copy())


def validate_cases(vertices_mm: np.ndarray, faces: np.ndarray, landmarks: Landmarks, cases: list[RemodellingCase],
                   valve_faces: np.ndarray | None = None, method: str = "log", local_target_ml: float | None = None,
                   mesh_settings: MeshSettings = DEFAULT_MESH,
                   progress: Callable[[str], None] | None = None,
                   remesh_mm: float | None = None) -> tuple[dict, list[CaseOutcome]]:
    """Run each case on the reference surface and score it.

    Parameters
    ----------
    vertices_mm, faces, landmarks, valve_faces
        The reference surface (closed, outward; mm) and its landmarks.
    cases : list of RemodellingCase
        The cases (:data:`.cases.PAPER_CASES` for the paper's tables).
    method : 'log' or 'linear'
        The reconstruction of local cases.
    local_target_ml : float, optional
        Override the local cases' target (ml); default each case's (the paper's 5 ml).
    mesh_settings : MeshSettings
        The volume mesh of every parcellation.
    progress : callable, optional
        Receives a line per step of the volume search (λ and the volume it gives) and per case.
    remesh_mm : float, optional
        Remesh the reference and each remodelled surface to this edge length (mm) before parcellating them
        (module docstring); the reference volumes returned are then the remeshed reference's.

    Returns
    -------
    (reference regional volumes in ml, list of CaseOutcome)
        A case that cannot be run (its target out of reach, say) has ``error`` set; the others go on.

    Examples
    --------
    >>> from rv_parcellation.core.inputs.phantom import make_phantom
    >>> p = make_phantom(resolution=16)
    >>> from rv_parcellation.core.remodelling.cases import load_case
    >>> summary, outcomes = validate_cases(p.ed_vertices_mm, p.faces, p.landmarks, [load_case("inlet_longitudinal")],
    ...                                    p.valve_faces, local_target_ml=1.0)
    >>> [(o.case.name, o.error, round(o.delta_ml["total"], 1)) for o in outcomes]
    [('inlet_longitudinal', None, 1.0)]
    >>> sorted(summary)                                         # the reference's regional volumes (ml)
    ['apical', 'inlet', 'outflow']
    """
    reference = validation_reference(vertices_mm, faces, landmarks, valve_faces, method, local_target_ml,
                                     mesh_settings, remesh_mm)
    return reference.reference_ml, [validate_case(reference, case, progress) for case in cases]


@dataclass(frozen=True)
class ValidationReference:
    """What every case of one reference surface shares: the surface, its parcellation's volumes and
    distances, its anatomical frame and the options (small enough to send to a worker process)."""

    vertices_mm: np.ndarray
    faces: np.ndarray
    landmarks: Landmarks
    valve_faces: np.ndarray | None
    distances: SurfaceDistances
    frame: AnatomicalFrame
    reference_ml: dict
    registration_ml: dict
    method: str = "log"
    local_target_ml: float | None = None
    mesh_settings: MeshSettings = DEFAULT_MESH
    remesh_mm: float | None = None


def validation_reference(vertices_mm: np.ndarray, faces: np.ndarray, landmarks: Landmarks,
                         valve_faces: np.ndarray | None = None, method: str = "log",
                         local_target_ml: float | None = None, mesh_settings: MeshSettings = DEFAULT_MESH,
                         remesh_mm: float | None = None) -> ValidationReference:
    """Parcellate the reference surface once for all its cases (parameters as :func:`validate_cases`)."""
    reference = parcellate(vertices_mm, faces, landmarks, mesh_settings=mesh_settings)
    reference_ml = registration_ml = dict(reference.volumes_ml)
    if remesh_mm is not None:  # the reference is meshed independently too: its own remeshing
        surface, carried_distances = _remodelled_surface(vertices_mm, faces, landmarks, reference.distances,
                                                         vertices_mm, remesh_mm)
        remeshed = parcellate(*surface, mesh_settings=mesh_settings)
        reference_ml = dict(remeshed.volumes_ml)
        registration_ml = dict(parcellate(surface[0], surface[1], distances=carried_distances,
                                          volume_mesh=remeshed.volume_mesh, mesh_settings=mesh_settings).volumes_ml)
    frame = anatomical_frame(vertices_mm, faces, landmarks, valve_faces)
    return ValidationReference(vertices_mm, faces, landmarks, valve_faces, reference.distances, frame, reference_ml,
                               registration_ml, method, local_target_ml, mesh_settings, remesh_mm)


def validate_case(reference: ValidationReference, case: RemodellingCase,
                  progress: Callable[[str], None] | None = None) -> CaseOutcome:
    """Remodel the reference by one case, parcellate the result both ways and score it (a case that cannot
    be run has ``error`` set)."""
    say = teller(progress)
    vertices_mm, faces, landmarks = reference.vertices_mm, reference.faces, reference.landmarks
    mesh_settings, reference_ml, registration_ml = reference.mesh_settings, reference.reference_ml, \
        reference.registration_ml
    clock = time.perf_counter()
    try:
        target = reference.local_target_ml if case.kind == "local" else None
        result = remodel(vertices_mm, faces, landmarks, case, reference.valve_faces, target_ml=target,
                         method=reference.method, distances=reference.distances, frame=reference.frame,
                         progress=lambda line: say(f"{case.name}: {line}"))
        surface, carried_distances = _remodelled_surface(vertices_mm, faces, landmarks, reference.distances,
                                                         result.vertices_mm, reference.remesh_mm)
        remodelled = parcellate(*surface, mesh_settings=mesh_settings)
    except RVParcellationError as error:
        say(f"{case.name}: not run: {error}")
        return CaseOutcome(case, None, None, None, None, None, None, None, time.perf_counter() - clock, str(error))
    delta = {r: remodelled.volumes_ml[r] - reference_ml[r] for r in REGIONS}
    accuracy, expected = parcellation_accuracy(delta, reference_ml, case)
    delta["total"] = sum(delta[r] for r in REGIONS)
    carried = parcellate(surface[0], surface[1], distances=carried_distances,
                         volume_mesh=remodelled.volume_mesh, mesh_settings=mesh_settings)
    carried_delta = {r: carried.volumes_ml[r] - registration_ml[r] for r in REGIONS}
    carried_accuracy, _ = parcellation_accuracy(carried_delta, registration_ml, case)
    carried_delta["total"] = sum(carried_delta[r] for r in REGIONS)
    mean_error = relative = largest = None  # a global case is affine: no reconstruction to score
    if case.kind == "local":
        mean_error, relative, largest = strain_reconstruction_error(vertices_mm, result, faces, reference.frame)
    outcome = CaseOutcome(case, result, delta, expected, accuracy, mean_error, relative, largest,
                          time.perf_counter() - clock, None, carried_delta, carried_accuracy)
    strain_note = f", strain error {relative:.2f}% of {largest:.3f}" if relative is not None else ""
    say(f"{case.name}: {delta['total']:+.2f} ml, accuracy {accuracy:.1f}% (registration {carried_accuracy:.1f}%)"
        f"{strain_note} ({outcome.seconds:.1f} s)")
    return outcome

"""Remodel a prepared surface and measure where its volume went: the Blender Remodel operator's one call.

:func:`remodel_with_regions` runs :func:`.validation.validate_cases` on one case (the validation's own
steps: parcellate the reference, remodel it, parcellate the remodelled surface on its own and score it),
with the target the user chose, and gives the remodelled vertices back in the numbering of the surface as
it was before the repair, so that a front end can store them as another frame of the same mesh (a
Blender shape key).
"""
from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass, replace

import numpy as np

from ..errors import OptionError, RVParcellationError
from ..inputs.prepare import PreparedSurface
from ..mesh import repair
from ..remodelling.cases import RemodellingCase, load_case
from ..remodelling.validation import CaseOutcome, validate_cases

__all__ = ["RegionalRemodel", "case_with_target", "remodel_with_regions", "to_input_numbering"]


@dataclass(frozen=True)
class RegionalRemodel:
    """A remodelled surface, in the input's numbering, with its regional volume change.

    Attributes
    ----------
    input_vertices_mm : (n_in, 3) float64 array
        The remodelled surface in the numbering of the input (before the repair): vertex ``i`` is input
        vertex ``i`` moved; a vertex the repair dropped keeps its input position (mm).
    outcome : CaseOutcome
        The validation of the case: ``result`` (the :class:`.growth.RemodelResult`, repaired
        numbering), ``delta_ml`` (per region and ``total``, ml), ``accuracy_percent`` and the strain
        reconstruction error.
    reference_ml : dict of str to float
        The reference's regional volumes (ml).
    """

    input_vertices_mm: np.ndarray
    outcome: CaseOutcome
    reference_ml: dict


def case_with_target(case: str | RemodellingCase, target_ml: float | None = None,
                     target_percent: float | None = None) -> RemodellingCase:
    """A preset name, a case file or a case, with its target replaced when one is given.

    Parameters
    ----------
    case : str or RemodellingCase
        A shipped preset (:func:`.cases.available_cases`), a case file path, or a case.
    target_ml, target_percent : float, optional
        The volume change (ml, or % of the enclosed volume); at most one. None keeps the case's.

    Returns
    -------
    RemodellingCase

    Raises
    ------
    OptionError
        Both targets given, or no such preset or file.
    """
    if target_ml is not None and target_percent is not None:
        raise OptionError("give the target as ml or as percent, not both")
    case = case if isinstance(case, RemodellingCase) else load_case(case)
    if target_ml is None and target_percent is None:
        return case
    return replace(case, target_ml=target_ml, target_percent=target_percent)


def to_input_numbering(prepared: PreparedSurface, input_vertices_mm: np.ndarray,
                       repaired_vertices_mm: np.ndarray) -> np.ndarray:
    """Vertices of the repaired numbering carried back to the input's (cap centres left out).

    Parameters
    ----------
    prepared : PreparedSurface
        The preparation whose ``repair.vertex_map`` links the numberings.
    input_vertices_mm : (n_in, 3) float array
        The input surface (positions of the vertices the repair dropped).
    repaired_vertices_mm : (n, 3) float array
        A surface in the repaired numbering.

    Returns
    -------
    (n_in, 3) float64 array
    """
    return repair.to_input_numbering(repaired_vertices_mm, prepared.repair.vertex_map, fill=input_vertices_mm)


def remodel_with_regions(input_vertices_mm: np.ndarray, prepared: PreparedSurface, case: RemodellingCase,
                         method: str = "log", progress: Callable[[str], None] | None = None) -> RegionalRemodel:
    """Remodel ``prepared`` by ``case`` and parcellate before and after (:func:`.validation.validate_cases`).

    Parameters
    ----------
    input_vertices_mm : (n_in, 3) float array
        The surface before the repair (mm), as ``prepared`` was made from.
    prepared : PreparedSurface
        The repaired surface and its landmarks (:func:`.prepare.prepare_surface`).
    case : RemodellingCase
        The prescription, with its target (:func:`case_with_target`).
    method : 'log' or 'linear'
        The reconstruction of local cases.
    progress : callable, optional
        Receives the validation's line.

    Returns
    -------
    RegionalRemodel

    Raises
    ------
    RVParcellationError
        The case cannot be run (its target out of reach, a bad method ...), in one line.
    """
    if method not in ("log", "linear"):
        raise OptionError(f"reconstruction method {method!r}: use log or linear")
    reference_ml, (outcome,) = validate_cases(prepared.vertices_mm, prepared.faces, prepared.landmarks, [case],
                                              prepared.valve_faces, method, progress=progress)
    if outcome.error is not None:
        raise RVParcellationError(f"remodelling by {case.name}: {outcome.error}")
    moved = to_input_numbering(prepared, input_vertices_mm, outcome.result.vertices_mm)
    return RegionalRemodel(moved, outcome, reference_ml)

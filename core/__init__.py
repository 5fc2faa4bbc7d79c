"""Core numerics of rv-parcellation (numpy in, small dataclasses out; never imports Blender).

One module per step of the method (Bernardino, Hodzic et al., Medical Image Analysis 2021):
``geodesics`` (eq. 1) → ``tetrahedralise`` → ``harmonic`` (eq. 2) → ``clipping`` (eq. 3) →
``parcellation`` (one frame) → ``ejection`` (ED/ES, regional EF). Input: ``io`` (files), ``repair``
(checks and repairs), ``landmarks``; ``subject`` joins them; ``phantom`` makes a test ventricle.
"""
from .clipping import REGION_LABELS, REGIONS
from .ejection import EjectionResult, parcellate_ed_es
from .io import read_mesh, read_tomtec_zip
from .landmarks import Landmarks, landmarks_preset, load_landmarks_json
from .parcellation import Parcellation, parcellate
from .repair import repair_surface
from .subject import load_subject

__all__ = ["REGIONS", "REGION_LABELS", "EjectionResult", "Landmarks", "Parcellation", "landmarks_preset",
           "load_landmarks_json", "load_subject", "parcellate", "parcellate_ed_es", "read_mesh", "read_tomtec_zip",
           "repair_surface"]

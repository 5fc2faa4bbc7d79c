"""Core numerics of rv-parcellation (numpy in, small dataclasses out; never imports Blender).

One module per step of the method (Bernardino, Hodzic et al., Medical Image Analysis 2021):
``geodesics`` (eq. 1) → ``tetrahedralise`` → ``harmonic`` (eq. 2) → ``clipping`` (eq. 3) →
``parcellation`` (one frame) → ``ejection`` (ED/ES, regional EF); ``anatomical_frame`` (eq. 4–6) →
``strain`` → ``beat_strain`` (strain over the beat); ``local_description`` → ``reconstruction`` →
``remodelling`` → ``validation`` (synthetic remodelling, §2.4). Input: ``io`` (files),
``surface_checks`` and ``repair``, ``landmarks``; ``prepare`` joins repair and landmarks for every front
end and ``subject`` adds the files; ``phantom`` makes a test ventricle. Every input error is an
:class:`~.errors.RVParcellationError`.
"""
from importlib import import_module

__version__ = "0.3.0"
"""The package's version (also in pyproject.toml and blender_manifest.toml; a test keeps them equal)."""

# Public names and the module each comes from; imported on first use, so that importing one step
# (as the Blender add-on does) does not load them all (scipy and the mesh libraries).
_EXPORTS = {
    "REGIONS": "clipping", "REGION_LABELS": "clipping",
    "EjectionResult": "ejection", "parcellate_ed_es": "cycle",
    "parcellate_cycle": "cycle", "CycleResult": "cycle", "parcellate_surface": "cycle",
    "read_mesh": "io", "read_tomtec_zip": "io",
    "Landmarks": "landmarks", "landmarks_preset": "landmarks", "load_landmarks_json": "landmarks",
    "Parcellation": "parcellation", "parcellate": "parcellation",
    "repair_surface": "repair", "check_surface": "surface_checks",
    "prepare_surface": "prepare", "PreparedSurface": "prepare",
    "load_subject": "subject", "Subject": "subject",
    "load_sequence": "sequence", "read_sequence": "sequence", "PreparedSequence": "sequence",
    "run_cycle": "cycle_job", "run_batch": "batch", "MeshSettings": "tetrahedralise",
    "RVParcellationError": "errors",
    "AnatomicalFrame": "anatomical_frame",  # not the function: its module has the same name
    "StrainField": "strain", "RegionalStrain": "strain", "strain_between": "strain", "regional_strain": "strain",
    "region_area_fractions": "triangle_split", "BeatStrain": "beat_strain", "strain_over_beat": "beat_strain",
    "run_strain": "strain_job",
    "describe": "local_description", "LocalDescription": "local_description",
    "reconstruct_linear": "reconstruction", "reconstruct_log": "reconstruction",
    "remodel": "remodelling", "RemodelResult": "remodelling",
    "load_case": "remodelling_presets", "RemodellingCase": "remodelling_presets",
    "validate_cases": "validation",
}
__all__ = sorted(_EXPORTS)


def __getattr__(name: str):
    if name in _EXPORTS:
        return getattr(import_module(f".{_EXPORTS[name]}", __name__), name)
    raise AttributeError(f"module {__name__!r} has no attribute {name!r}")

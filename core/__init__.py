"""Core numerics of rv-parcellation (numpy in, small dataclasses out; never imports Blender).

Built in floors, each importing only lower ones (README: "Where things are"): the shared vocabulary
(``errors``, ``landmarks``, ``frames``); ``mesh`` (geometry with no anatomy) and ``io`` (files);
``parcellation`` (the paper's §2.1: geodesics eq. 1 → tetrahedralise → harmonic eq. 2 → clipping eq. 3 →
one frame → ejection, and the beat); ``strain`` (eq. 4–6); ``reproducibility``; ``remodelling`` (§2.4);
``inputs`` (files or arrays to a ready surface or sequence); ``outputs``; ``jobs`` (one per ``rvparc``
command); ``sidebar`` (the bpy-free half of the Blender panels); ``cli``. Every input error is an
:class:`~.errors.RVParcellationError`.
"""
from importlib import import_module

__version__ = "0.3.2"
"""The package's version (also in pyproject.toml and blender_manifest.toml; a test keeps them equal)."""

# Public names and the module each comes from; imported on first use, so that importing one step
# (as the Blender add-on does) does not load them all (scipy and the mesh libraries).
_EXPORTS = {
    "REGIONS": "parcellation.clipping", "REGION_LABELS": "parcellation.clipping",
    "EjectionResult": "parcellation.ejection", "parcellate_ed_es": "parcellation.cycle",
    "parcellate_cycle": "parcellation.cycle", "CycleResult": "parcellation.cycle",
    "parcellate_surface": "parcellation.cycle",
    "read_mesh": "io", "read_tomtec_zip": "io",
    "Landmarks": "landmarks", "landmarks_preset": "landmarks", "load_landmarks_json": "landmarks",
    "Parcellation": "parcellation.single_frame", "parcellate": "parcellation.single_frame",
    "repair_surface": "mesh.repair", "check_surface": "mesh.surface_checks",
    "prepare_surface": "inputs.prepare", "PreparedSurface": "inputs.prepare",
    "load_subject": "inputs.subject", "Subject": "inputs.subject",
    "load_sequence": "inputs.sequence", "read_sequence": "inputs.sequence", "PreparedSequence": "inputs.sequence",
    "run_cycle": "jobs.cycle_job", "run_batch": "jobs.batch", "MeshSettings": "parcellation.tetrahedralise",
    "RVParcellationError": "errors",
    "AnatomicalFrame": "strain.anatomical_frame",  # not the function: its module has the same name
    "StrainField": "strain.surface_strain", "RegionalStrain": "strain.surface_strain",
    "strain_between": "strain.surface_strain", "regional_strain": "strain.surface_strain",
    "region_area_fractions": "parcellation.triangle_split", "BeatStrain": "strain.beat_strain",
    "strain_over_beat": "strain.beat_strain",
    "run_strain": "jobs.strain_job",
    "describe": "remodelling.local_description", "LocalDescription": "remodelling.local_description",
    "reconstruct_linear": "remodelling.reconstruction", "reconstruct_log": "remodelling.reconstruction",
    "remodel": "remodelling.growth", "RemodelResult": "remodelling.growth",
    "load_case": "remodelling.cases", "RemodellingCase": "remodelling.cases",
    "validate_cases": "remodelling.validation",
}
__all__ = sorted(_EXPORTS)


def __getattr__(name: str):
    if name in _EXPORTS:
        return getattr(import_module(f".{_EXPORTS[name]}", __name__), name)
    raise AttributeError(f"module {__name__!r} has no attribute {name!r}")

"""The surfaces of the accuracy tests (tests/test_accuracy.py) and their stored converged references
(tests/data/accuracy_references.json, made by tools/make_references.py)."""
from __future__ import annotations

import hashlib
import json
from pathlib import Path

import numpy as np

from rv_parcellation.core.inputs.phantom import irregular_variants, make_phantom
from rv_parcellation.core.inputs.prepare import PreparedSurface, prepare_surface
from rv_parcellation.core.io import read_mesh
from rv_parcellation.core.parcellation.clipping import REGIONS
from rv_parcellation.core.parcellation.single_frame import parcellate
from support.shapes import SHARED_DATA

OUTPUT = Path(__file__).resolve().parents[1] / "data" / "accuracy_references.json"
SHARED = SHARED_DATA / "tomtec_synthetic"
PHANTOM_CASES = ["phantom", "phantom, anisotropic", "phantom, jittered", "phantom, open two patches"]
TOMTEC_CASES = ["shared TomTec frame", "shared TomTec frame, fan-capped valves"]


ANISOTROPIC_RESOLUTION = 20
"""The anisotropic phantom's resolution: its triangles are as poor as at 30 (median aspect 3.6, so the
default mesh optimises; unoptimised it is 0.5% off), and fTetWild's optimisation takes 6 s, not 21 s."""


def phantom_case(name: str) -> PreparedSurface:
    resolution = ANISOTROPIC_RESOLUTION if name == "phantom, anisotropic" else 30
    return prepare_surface(*irregular_variants(make_phantom(resolution=resolution))[name])


def tomtec_case(fan_capped: bool) -> PreparedSurface:
    mesh = read_mesh(SHARED / "synthetic_ed.vtk")
    faces = mesh.faces
    if fan_capped:  # valves open, then capped by the repair with fans of long thin triangles
        keep = np.ones(len(faces), dtype=bool)
        keep[json.loads((SHARED / "landmarks.json").read_text())["valve_faces"]] = False
        faces = faces[keep]
    return prepare_surface(mesh.vertices_mm, faces, "auto" if fan_capped else "tomtec")


def accuracy_cases() -> dict[str, PreparedSurface]:
    """Every case by name (the shared TomTec ones only when ../shared is there)."""
    cases = {name: phantom_case(name) for name in PHANTOM_CASES}
    if SHARED.is_dir():
        cases.update({TOMTEC_CASES[0]: tomtec_case(False), TOMTEC_CASES[1]: tomtec_case(True)})
    return cases


def fingerprint(surface: PreparedSurface) -> str:
    """A hash of the prepared surface (vertices to 0.1 µm, faces, landmarks): the reference's input (coarse
    enough that rounding differences between machines do not change it)."""
    digest = hashlib.sha256((np.round(surface.vertices_mm, 4) + 0.0).tobytes())  # + 0.0: no -0.0
    digest.update(np.ascontiguousarray(surface.faces, dtype=np.int64).tobytes())
    for name in ("apex", "tricuspid", "pulmonary"):
        digest.update(np.asarray(getattr(surface.landmarks, name), dtype=np.int64).tobytes())
    return digest.hexdigest()[:16]


def regional(surface: PreparedSurface, settings) -> np.ndarray:
    """(3,) regional volumes (ml) of one surface on a volume mesh made with ``settings``."""
    result = parcellate(surface.vertices_mm, surface.faces, surface.landmarks, mesh_settings=settings)
    return np.array([result.volumes_ml[r] for r in REGIONS])


def reference_settings() -> dict:
    """The reference's mesh settings as stored (a changed setting makes the stored references stale)."""
    from dataclasses import asdict

    from rv_parcellation.core.parcellation.tetrahedralise import REFINED_REFERENCE_MESH

    return asdict(REFINED_REFERENCE_MESH)


def stored_reference(name: str, surface: PreparedSurface) -> np.ndarray:
    """The stored reference of a case; AssertionError naming the script when it is missing or stale."""
    document = json.loads(OUTPUT.read_text()) if OUTPUT.is_file() else {"settings": None, "cases": {}}
    assert document["settings"] == reference_settings(), (
        "the reference mesh settings have changed since the references were computed: run python "
        "tools/make_references.py")
    cases = document["cases"]
    assert name in cases, f"no stored reference for {name!r}: run python tools/make_references.py"
    assert cases[name]["fingerprint"] == fingerprint(surface), (
        f"the surface of {name!r} has changed since its reference was computed: run python tools/make_references.py")
    return np.array(cases[name]["regional_ml"])

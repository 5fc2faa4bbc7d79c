"""Shared pieces of the Blender tests (tests/test_blender*.py): constants, starting bpy, test objects.

``bpy`` can be imported once per process, so the ``blender`` fixture (tests/conftest.py) is session
scoped and every Blender test file shares it. Blender's user folders point at a temporary folder before
``bpy`` is imported, so no user preferences, add-ons or extensions leak in or out.
"""
from __future__ import annotations

import importlib
import importlib.util
import inspect
import os
import shutil
import sys
from pathlib import Path
from types import SimpleNamespace

import numpy as np
import pytest

from support.shapes import uv_sphere

ROOT = Path(__file__).resolve().parents[2]
DEV_REPO = "rv_dev"  # user extension repository whose folder holds rv_parcellation -> this checkout
DEV_MODULE = f"bl_ext.{DEV_REPO}.rv_parcellation"
INSTALLED_MODULE = "bl_ext.user_default.rv_parcellation"
OPERATOR_CLASS = "RV_PARCELLATION_OT_parcellate"
PANEL_CLASS = "RV_PARCELLATION_PT_panel"
WHEEL_MODULES = ("scipy", "pygeodesic", "pytetwild")




def skip_without_bpy() -> None:
    """Skip the calling test module when bpy is not installed (call at module level)."""
    if importlib.util.find_spec("bpy") is None:
        pytest.skip("bpy (Blender as a Python module: pip install bpy==5.0.1 'numpy<2') is not installed",
                    allow_module_level=True)


def start_blender(home: Path) -> SimpleNamespace:
    """Import bpy with its user folders under ``home`` and link this checkout as a user extension."""
    if "bpy" in sys.modules:
        pytest.fail("bpy was imported before the blender fixture could point Blender's user folders at a "
                    "temporary folder: import bpy only through the blender fixture (tests/conftest.py)")
    for kind in ("RESOURCES", "CONFIG", "SCRIPTS", "EXTENSIONS", "DATAFILES"):
        os.environ[f"BLENDER_USER_{kind}"] = str(home / kind.lower())
    try:
        import bpy
    except ImportError as error:
        pytest.skip(f"bpy is installed but does not import ({error})")
    assert Path(bpy.utils.user_resource("EXTENSIONS")).is_relative_to(home)

    # The extension's module name is its folder's name, so link the checkout (any folder name) as
    # rv_parcellation inside a local user repository.
    repo_dir = home / "dev_repo"
    repo_dir.mkdir()
    try:
        (repo_dir / "rv_parcellation").symlink_to(ROOT, target_is_directory=True)
    except OSError:  # no symlink rights (Windows): a copy of the sources will do
        shutil.copytree(ROOT, repo_dir / "rv_parcellation",
                        ignore=shutil.ignore_patterns(".git", "wheels", "dist", "__pycache__"))
    bpy.context.preferences.extensions.repos.new(
        name="rv_parcellation source", module=DEV_REPO, custom_directory=str(repo_dir), source="USER"
    )
    return SimpleNamespace(bpy=bpy, home=home)


def stop_blender(blender: SimpleNamespace) -> None:
    """Disable the extension (both copies) and take Blender's wheel folders off sys.path."""
    bpy, home = blender.bpy, blender.home
    for module in (DEV_MODULE, INSTALLED_MODULE):
        if bpy.context.preferences.addons.get(module) is not None:
            bpy.ops.preferences.addon_disable(module=module)
    # Blender put the extensions' wheel folder on sys.path: later tests import from the environment.
    sys.path[:] = [p for p in sys.path if not Path(p).is_relative_to(home)]



def enable(bpy, module: str):
    if bpy.context.preferences.addons.get(module) is None:
        assert bpy.ops.preferences.addon_enable(module=module) == {"FINISHED"}
    assert bpy.context.preferences.addons.get(module) is not None, f"{module} did not enable"
    return importlib.import_module(module)


def disable(bpy, module: str) -> None:
    if bpy.context.preferences.addons.get(module) is not None:
        assert bpy.ops.preferences.addon_disable(module=module) == {"FINISHED"}


# --- test surfaces --------------------------------------------------------------------------------

def uv_sphere_with_sets(radius_mm=30.0, n_lon=36, n_lat=18):
    """shapes.uv_sphere with three sets of three equator vertices 120 degrees apart (regions ~ thirds)."""
    vertices, faces = uv_sphere(radius_mm, n_lon, n_lat)
    row = n_lat // 2 - 1
    idx = lambda j: 1 + row * n_lon + (j % n_lon)  # noqa: E731
    sets = [np.array([idx(k * n_lon // 3 + d) for d in (-1, 0, 1)]) for k in range(3)]
    return vertices, faces, dict(zip(("apex", "tricuspid", "pulmonary"), sets))


def rv_surface(kind: str):
    """(vertices_mm, faces, {landmark name: vertex indices}) of the UV sphere or core's phantom RV."""
    if kind == "sphere":
        return uv_sphere_with_sets()
    if importlib.util.find_spec("rv_parcellation.core.inputs.phantom") is None:
        pytest.skip("rv_parcellation.core.inputs.phantom does not exist yet")
    from rv_parcellation.core.inputs.phantom import make_phantom

    try:
        phantom = make_phantom()
    except Exception as error:  # its own tests cover it; here it is only a realistic input
        pytest.skip(f"core.phantom.make_phantom() fails ({type(error).__name__}: {error})")
    sets = {name: np.asarray(getattr(phantom.landmarks, name)) for name in ("apex", "tricuspid", "pulmonary")}
    return phantom.ed_vertices_mm, phantom.faces, sets


def mesh_object(bpy, name, vertices, faces, groups: dict[str, np.ndarray]):
    mesh = bpy.data.meshes.new(name)
    mesh.from_pydata(np.asarray(vertices, dtype=np.float64), [], np.asarray(faces))
    mesh.update()
    obj = bpy.data.objects.new(name, mesh)
    bpy.context.scene.collection.objects.link(obj)
    for group, indices in groups.items():
        obj.vertex_groups.new(name=group).add([int(i) for i in indices], 1.0, "REPLACE")
    return obj


def landmark_groups(sets: dict[str, np.ndarray]) -> dict[str, np.ndarray]:
    return {f"rv_{name}": indices for name, indices in sets.items()}


def make_active(bpy, obj) -> None:
    for other in bpy.context.view_layer.objects:
        other.select_set(False)
    bpy.context.view_layer.objects.active = obj
    obj.select_set(True)


def active_empty(bpy):
    """A new empty (an object without a mesh) linked to the scene and made the active object."""
    empty = bpy.data.objects.new("empty", None)
    bpy.context.scene.collection.objects.link(empty)
    make_active(bpy, empty)
    return empty


def mesh_arrays(obj):
    bridge = importlib.import_module(f"{DEV_MODULE}.rv_addon.mesh_bridge")
    return bridge.surface_from_object(obj)


def relative(a: float, b: float) -> float:
    return abs(a - b) / abs(b)




class RecordingLayout:
    """Records what a panel's draw() puts in its layout (there is no UI to draw into headless).

    ``label``, ``operator`` and ``prop`` calls are recorded as ``(kind, text or idname or property,
    icon)``; every other layout call (box, row, column, split, separator ...) records nothing and
    returns the layout itself, so nested layouts record into the same list.
    """

    def __init__(self, lines):
        self.lines = lines

    def label(self, text="", icon="NONE", **kwargs):
        self.lines.append(("label", text, icon))

    def operator(self, idname, **kwargs):
        self.lines.append(("operator", idname, kwargs.get("icon", "NONE")))
        return SimpleNamespace()  # operator properties may be set on it

    def prop(self, data, prop, **kwargs):
        self.lines.append(("prop", prop, kwargs.get("icon", "NONE")))

    def __getattr__(self, name):
        return lambda *args, **kwargs: self


def draw_panel(bpy, panel_class, context=None) -> list[tuple[str, str, str]]:
    """The lines :class:`RecordingLayout` records when ``panel_class.draw`` runs in ``context``."""
    lines = []
    panel_class.draw(SimpleNamespace(layout=RecordingLayout(lines)), context or bpy.context)
    return lines


def replay_first_volume_mesh(monkeypatch) -> list:
    """Make every tetrahedralisation after the first return the first's volume mesh.

    Both the extension's core (``bl_ext...core.parcellation.single_frame`` and ``.cycle``) and the pip-installed
    one are patched, so
    an operator and the command line it is compared with parcellate the same tetrahedra (fTetWild is not
    deterministic). Returns the list that holds the first volume mesh once it is made.
    """
    meshes = []
    for module in (importlib.import_module(f"{root}.core.{name}") for root in (DEV_MODULE, "rv_parcellation")
                   for name in ("parcellation.single_frame", "parcellation.cycle")):  # one frame, and a beat
        real = module.tetrahedralise
        monkeypatch.setattr(module, "tetrahedralise", lambda *a, real=real, **k: meshes[0] if meshes else
                            meshes.append(real(*a, **k)) or meshes[0])
    return meshes


TOMTEC_ZIP = ("tomtec_synthetic", "synthetic.UCD.data.zip")


def execute_directly(bpy, class_name: str, **properties):
    """(the operator's execute result, its reports, the messages) with the given properties."""
    call = DirectCall(getattr(bpy.types, class_name), **properties)
    result = call.execute(bpy.context)
    return result, call.reports, [message for _, message in call.reports]


def key_coordinates(obj, name: str) -> np.ndarray:
    block = obj.data.shape_keys.key_blocks[name]
    co = np.empty(len(block.data) * 3, dtype=np.float32)
    block.data.foreach_get("co", co)
    return co.reshape(-1, 3).astype(np.float64)


def as_float32(values) -> np.ndarray:
    return np.asarray(values).astype(np.float32).astype(np.float64)


def group_indices(obj, group: str) -> np.ndarray:
    index = obj.vertex_groups[group].index
    return np.array([v.index for v in obj.data.vertices if any(g.group == index for g in v.groups)])


class DirectCall:
    """Stands in for an operator instance: given properties, its class's methods, and recorded reports."""

    def __init__(self, cls, **properties):
        self._cls = cls
        self.reports = []
        self.__dict__.update(properties)

    def report(self, kind, message):
        self.reports.append((set(kind), message))

    def __getattr__(self, name):
        static = inspect.getattr_static(self._cls, name)
        value = getattr(self._cls, name)
        if isinstance(static, (staticmethod, classmethod)) or not inspect.isfunction(value):
            return value
        return value.__get__(self)


def image_rgba(bpy, path) -> np.ndarray:
    """(h, w, 4) float RGBA of an image file as Blender loads it (row 0 at the bottom, Blender's order)."""
    image = bpy.data.images.load(str(path))
    try:
        w, h = image.size
        rgba = np.empty(w * h * 4, dtype=np.float32)
        image.pixels.foreach_get(rgba)
    finally:
        bpy.data.images.remove(image)
    return rgba.reshape(h, w, 4)


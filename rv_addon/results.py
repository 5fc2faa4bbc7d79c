"""Write a parcellation into the scene: region objects, materials, custom properties on the source.

Outputs of the tool live in the collection "<source> regions" (hidden in the viewport and in renders
when it is made: the source shows its regions as colours) and carry the custom property
``rv_parcellation_source`` (the source object's name). Running Parcellate again on the same object
deletes the region objects in that collection that carry the mark, and makes new ones: they are
outputs, not user data (move one out of the collection to keep it). The source object, objects
without the mark and objects outside the collection are never touched.

Region colours (viewport colour and Principled BSDF base colour, linear RGBA):
inlet blue, RVOT orange, apical green.
"""
from __future__ import annotations

import bpy

from ..core.parcellation.regions import REGION_LABELS, REGIONS
from .running import REGION_OBJECT_KEY, SOURCE_OBJECT_KEY

REGION_COLOURS = {
    "inlet": (0.10, 0.30, 0.90, 1.0),    # blue
    "outflow": (0.95, 0.40, 0.05, 1.0),  # orange (RVOT)
    "apical": (0.15, 0.70, 0.20, 1.0),   # green
}
SOURCE_KEY = SOURCE_OBJECT_KEY
REGION_KEY = REGION_OBJECT_KEY
VOLUMES_KEY = "rv_volumes_ml"
SUMMARY_KEY = "rv_parcellation"


def collection_name(source: bpy.types.Object) -> str:
    return f"{source.name} regions"


def object_name(source: bpy.types.Object, region: str) -> str:
    return f"{source.name} {REGION_LABELS[region]}"


def region_material(region: str) -> bpy.types.Material:
    """The shared material of a region ("RV Inlet", "RV RVOT", "RV Apical"), made once, colour reset."""
    material = next((m for m in bpy.data.materials if m.get(REGION_KEY) == region), None)
    if material is None:
        material = bpy.data.materials.new(f"RV {REGION_LABELS[region]}")
        material[REGION_KEY] = region
    colour = REGION_COLOURS[region]
    material.diffuse_color = colour
    tree = material.node_tree
    if tree is not None:
        for node in tree.nodes:
            if node.type == "BSDF_PRINCIPLED":
                node.inputs["Base Color"].default_value = colour
    return material


def _is_output_of(id_block, source: bpy.types.Object) -> bool:
    return id_block.get(SOURCE_KEY) == source.name and id_block is not source


def find_output_collection(source: bpy.types.Object) -> bpy.types.Collection | None:
    return next((c for c in bpy.data.collections if _is_output_of(c, source)), None)


def _remove_objects(objects) -> None:
    """Delete objects and the meshes only they used."""
    for obj in objects:
        mesh = obj.data
        bpy.data.objects.remove(obj)
        if mesh is not None and mesh.users == 0:
            bpy.data.meshes.remove(mesh)


def remove_outputs(source: bpy.types.Object, keep=()) -> None:
    """Delete the region objects (and their meshes) made from ``source`` before, except ``keep``."""
    collection = find_output_collection(source)
    if collection is None:
        return
    _remove_objects([o for o in collection.objects if _is_output_of(o, source) and o not in keep])


def output_collection(source: bpy.types.Object, scene: bpy.types.Scene) -> bpy.types.Collection:
    """The collection holding the source's regions, made (and linked to the scene) if needed."""
    collection = find_output_collection(source)
    if collection is None:
        collection = bpy.data.collections.new(collection_name(source))
        collection[SOURCE_KEY] = source.name
        # hidden when made (the source shows the regions as colours); the user may show it, and it stays so
        collection.hide_viewport = collection.hide_render = True
    if collection not in scene.collection.children_recursive:
        scene.collection.children.link(collection)
    return collection


def write_regions(source: bpy.types.Object, result, scene: bpy.types.Scene) -> list[bpy.types.Object]:
    """Replace the source's region objects with the regions of ``result`` (a core Parcellation).

    All or nothing: the new objects are made first and the old ones removed only then; if making them
    fails, the new ones are removed and the old ones stay.
    """
    from .mesh_bridge import mesh_object_from_arrays

    collection = output_collection(source, scene)
    objects = []
    try:
        for region in REGIONS:
            vertices_mm, faces = result.display_surface(region)  # manifold, without slivers
            obj = mesh_object_from_arrays(f"{object_name(source, region)} (new)", vertices_mm, faces, collection)
            objects.append(obj)
            obj[SOURCE_KEY] = source.name
            obj[REGION_KEY] = region
            obj.data.materials.append(region_material(region))
            obj.color = REGION_COLOURS[region]
    except BaseException:
        _remove_objects(objects)
        raise
    remove_outputs(source, keep=objects)
    for obj in objects:
        obj.name = obj.data.name = object_name(source, obj[REGION_KEY])
    return objects


def store_volumes(source: bpy.types.Object, result, n_vertices: int, report=(), distances: str = "geodesic") -> None:
    """Volumes (ml), checks, the distance method and the preparation report (one line each) as custom
    properties of the source."""
    source[VOLUMES_KEY] = {region: float(result.volumes_ml[region]) for region in REGIONS}
    source[SUMMARY_KEY] = {
        "total_ml": float(result.volume_mesh_volume_ml),
        "enclosed_volume_ml": float(result.enclosed_volume_ml),
        "relative_volume_difference": float(result.relative_volume_difference),
        "seconds": float(sum(result.timings_s.values())),
        "n_vertices": int(n_vertices),
        "report": "\n".join(report),
        "distances": distances,
        "error_ml": {region: float(ml) for region, ml in result.error_ml.items()},
    }


def stored_volumes(source: bpy.types.Object) -> tuple[dict[str, float], dict] | None:
    """(volumes by region, summary) stored on the object by :func:`store_volumes`, or None."""
    volumes = source.get(VOLUMES_KEY)
    summary = source.get(SUMMARY_KEY)
    if volumes is None or summary is None:
        return None
    return {region: float(volumes[region]) for region in REGIONS if region in volumes}, summary.to_dict()

"""What a Workbench render (F12) shows after Import and Parcellate of a CMR-like beat (rv_addon/beat_bridge.py).

The hard synthetic beat (an open two-patch export with thin triangles, its valves fan-capped by the
repair) is imported as a folder of OBJ frames and parcellated; the camera the import places looks as the
region figures do (core.sidebar.framing.surface_camera). Before, F12 rendered the surface grey: the
regions were colours of the viewport's Solid shading only.
"""
from __future__ import annotations

import numpy as np
from support.blender import image_rgba, skip_without_bpy

skip_without_bpy()


def _render(bpy, path) -> np.ndarray:
    """(h, w, 4) float RGBA of a Workbench render of the scene (transparent background)."""
    bpy.context.scene.render.filepath = str(path)
    bpy.ops.render.render(write_still=True)
    return image_rgba(bpy, path)


def _linear(srgb: np.ndarray) -> np.ndarray:
    """sRGB-encoded values in [0, 1] to linear light (shading scales these, not the encoded values)."""
    srgb = np.asarray(srgb, dtype=np.float64)
    return np.where(srgb <= 0.04045, srgb / 12.92, ((srgb + 0.055) / 1.055) ** 2.4)


def _region_shares(rgba: np.ndarray, palette: dict) -> dict:
    """Each colour's share of the object's pixels, by nearest chromaticity of linear light (diffuse lighting
    scales linear RGB alike; the PNG's 8-bit values are sRGB-encoded)."""
    drawn = rgba[..., 3] > 0.5
    rgb = _linear(rgba[drawn][:, :3])
    chroma = rgb / np.maximum(rgb.sum(axis=1, keepdims=True), 1e-9)
    names = list(palette)
    targets = np.array([_linear(palette[n][:3]) / _linear(palette[n][:3]).sum() for n in names])
    nearest = np.argmin(np.linalg.norm(chroma[:, None, :] - targets[None], axis=2), axis=1)
    # Workbench's studio light adds grey (ambient, highlights) and shading darkens: a region's pixels lie up
    # to ~0.3 from its colour (median 0.11-0.13); grey (valves, edges, highlights) is >= 0.6 from every one
    close = np.linalg.norm(chroma - targets[nearest], axis=1) < 0.3
    return {name: float(np.mean(close & (nearest == k))) for k, name in enumerate(names)}


def test_a_workbench_render_after_parcellate_shows_every_region_the_same_twice_and_at_es(blender, dev_addon,
                                                                                         tmp_path):
    import importlib

    from support.blender import DEV_MODULE

    from rv_parcellation.core.inputs.phantom import hard_beat
    from rv_parcellation.core.io import write_obj

    bpy = blender.bpy
    frames, faces, _, es = hard_beat(n_frames=6)
    folder = tmp_path / "cmr beat"
    folder.mkdir()
    for k, frame in enumerate(frames):
        write_obj(folder / f"cmr_{k:02d}.obj", frame, faces)
    scene = bpy.context.scene
    scene.render.engine = "BLENDER_WORKBENCH"
    # the render's shape before Import, which frames the camera for it
    scene.render.resolution_x, scene.render.resolution_y, scene.render.resolution_percentage = 200, 150, 100
    assert bpy.ops.rv_parcellation.import_beat(filepath=str(folder)) == {"FINISHED"}
    obj = bpy.context.active_object
    assert bpy.ops.rv_parcellation.parcellate() == {"FINISHED"}
    scene.render.film_transparent = True
    scene.render.image_settings.file_format = "PNG"
    assert scene.display.shading.color_type == "VERTEX"  # set by Parcellate: the render shows the regions

    scene.view_settings.view_transform = "Standard"  # colours as given (AgX, the default, desaturates them)
    # the face colours are written as sRGB (color_srgb): the rendered pixels hold them as they are
    palette = {region: np.asarray(rgba[:3]) for region, rgba in
               importlib.import_module(f"{DEV_MODULE}.rv_addon.results").REGION_COLOURS.items()}
    first = _render(bpy, tmp_path / "ed_a.png")
    again = _render(bpy, tmp_path / "ed_b.png")
    assert np.array_equal(first, again)  # no flicker: the region objects are hidden, nothing coincides
    shares = _region_shares(first, palette)
    assert (first[..., 3] > 0.5).mean() > 0.1  # the camera the import placed sees the object
    # Measured: inlet 19%, RVOT 25%, apical 35% of the object's pixels; valves, edges and highlights the rest.
    # (The camera had looked from a fixed world direction: inlet 43%, RVOT 19%, apical 25%; the same with the
    # old classifier, which took chromaticity of sRGB-encoded pixels, read 30%, 12% and 24%.)
    assert all(share >= 0.15 for share in shares.values()) and sum(shares.values()) > 0.7, shares

    es_scene_frame = obj.rv_beat.frames[es].scene_frame
    scene.frame_set(es_scene_frame)
    at_es = _render(bpy, tmp_path / "es.png")
    shares_es = _region_shares(at_es, palette)
    assert not np.array_equal(at_es[..., 3] > 0.5, first[..., 3] > 0.5)  # the surface moved
    # measured at ES: inlet 22%, RVOT 23%, apical 28%
    assert sum(shares_es.values()) > 0.6 and all(s >= 0.15 for s in shares_es.values()), shares_es

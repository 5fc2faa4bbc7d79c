"""The region picture: a valid PNG, the regions where the method puts them, apex at the bottom."""
import numpy as np
from support.png import read_png

from rv_parcellation.core.inputs.phantom import make_phantom
from rv_parcellation.core.outputs.figure import REGION_RGB, VALVE_RGB, render_regions, write_png
from rv_parcellation.core.parcellation.geodesics import landmark_distances


def hue_mask(image, rgb):
    """Pixels whose colour is a shade of rgb (flat shading scales all channels alike)."""
    rgb = np.array(rgb, dtype=float)
    px = image.astype(float)
    scale = (px @ rgb) / (rgb @ rgb)
    painted = ~np.all(image == 255, axis=-1)
    return (np.abs(px - scale[..., None] * rgb).max(axis=-1) < 3) & (scale > 0.3) & painted  # not borders


def test_phantom_picture_shows_three_regions_valves_and_the_apex_at_the_bottom(tmp_path):
    phantom = make_phantom(resolution=24)
    d = landmark_distances(phantom.ed_vertices_mm, phantom.faces, phantom.landmarks).as_columns()
    image = render_regions(phantom.ed_vertices_mm, phantom.faces, d, phantom.valve_faces, height_px=200)
    assert image.shape[0] == 200 and image.dtype == np.uint8
    assert np.all(image[0, 0] == 255)  # background
    masks = {name: hue_mask(image, rgb) for name, rgb in REGION_RGB.items()}
    painted = ~np.all(image == 255, axis=-1)
    for name, mask in masks.items():
        assert mask.sum() > 0.1 * painted.sum(), name
    assert hue_mask(image, VALVE_RGB).sum() > 0.02 * painted.sum()
    unflagged = render_regions(phantom.ed_vertices_mm, phantom.faces, d, None, height_px=200)
    assert hue_mask(unflagged, VALVE_RGB).sum() == 0
    rows = np.arange(image.shape[0])[:, None]
    assert (rows * masks["apical"]).sum() / masks["apical"].sum() > (rows * masks["inlet"]).sum() / masks["inlet"].sum()
    written = read_png(write_png(tmp_path / "regions.png", image))
    assert np.array_equal(written, image)

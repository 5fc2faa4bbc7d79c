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


def test_each_view_draws_the_nearest_faces_turned_towards_its_viewer_unmirrored():
    """The views' z-buffer kept the farthest face turned towards the viewer whenever the SVD's signs made
    the frame left-handed (5 of 6 real TomTec frames): a wall behind another was drawn over it. A surface
    and its mirror image (the mirror had the left-handed frame), with a small sphere in front of one side:
    the sphere hides what is behind it in that side's view and is hidden in the other's; each view draws
    only faces turned towards its viewer (:func:`view_frame`), unmirrored."""
    from support.shapes import uv_sphere

    from rv_parcellation.core.inputs.phantom import hard_beat
    from rv_parcellation.core.inputs.prepare import prepare_surface
    from rv_parcellation.core.outputs.figure import render_face_colours, view_frame

    frames, faces, _, _ = hard_beat(n_frames=3)
    surface = prepare_surface(frames[0], faces, "auto")  # closed (valves capped), oriented outward
    apex = int(surface.landmarks.apex[0])
    red, blue, green = (255.0, 0.0, 0.0), (0.0, 0.0, 255.0), (0.0, 160.0, 0.0)
    mirrored = (surface.vertices_mm * [-1.0, 1.0, 1.0], surface.faces[:, ::-1])
    for v, f in ((surface.vertices_mm, surface.faces), mirrored):
        frame = view_frame(v, apex)
        assert np.allclose(frame @ frame.T, np.eye(3), atol=1e-12) and np.linalg.det(frame) > 0.999
        tri = v[f]
        normal = np.cross(tri[:, 1] - tri[:, 0], tri[:, 2] - tri[:, 0])
        rgb = np.where((normal @ frame[2] > 0)[:, None], [red], [blue])
        image = render_face_colours(v, f, rgb, apex, height_px=160)
        half = image.shape[1] // 2
        painted = ~np.all(image == 255, axis=-1)
        a, b = slice(0, half), slice(half, None)
        assert hue_mask(image, red)[:, a].sum() > 0.95 * painted[:, a].sum() and hue_mask(image, blue)[:, a].sum() == 0
        assert hue_mask(image, blue)[:, b].sum() > 0.95 * painted[:, b].sum() and hue_mask(image, red)[:, b].sum() == 0

        # unmirrored: the faces on the frame's right side are drawn on the right of view A, the left of B
        across = tri.mean(axis=1) @ frame[0]
        image = render_face_colours(v, f, np.where((across > np.median(across))[:, None], [red], [blue]), apex, 160)
        columns = np.arange(image.shape[1])[None, :]
        for view, sign in ((a, 1), (b, -1)):
            right, left = hue_mask(image, red)[:, view], hue_mask(image, blue)[:, view]
            assert sign * ((columns[:, view] * right).sum() / right.sum()
                           - (columns[:, view] * left).sum() / left.sum()) > 10

        # occlusion: a sphere in front of the surface's centre on view A's side
        ball, ball_faces = uv_sphere(4.0, 16, 8)
        ball = ball + v.mean(axis=0) + (np.max((v - v.mean(axis=0)) @ frame[2]) + 6.0) * frame[2]
        both, both_faces = np.vstack([v, ball]), np.vstack([f, ball_faces + len(v)])
        assert np.allclose(view_frame(both, apex), frame, atol=0.05)  # the sphere barely moves the frame
        rgb = np.vstack([np.tile(red, (len(f), 1)), np.tile(green, (len(ball_faces), 1))])
        image = render_face_colours(both, both_faces, rgb, apex, height_px=160)
        seen = hue_mask(image, green)
        assert seen[:, a].sum() > 30 and seen[:, b].sum() == 0, (seen[:, a].sum(), seen[:, b].sum())

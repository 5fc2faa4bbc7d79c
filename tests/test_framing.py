"""Where the camera goes after Import (core/sidebar/framing.py): the whole ventricle in view, seen as the
region figures see it, from the side that shows the three regions best."""
import numpy as np
import pytest

from rv_parcellation.core.inputs.phantom import hard_beat
from rv_parcellation.core.inputs.prepare import prepare_surface
from rv_parcellation.core.outputs.figure import view_frame
from rv_parcellation.core.parcellation.cycle import parcellate_surface
from rv_parcellation.core.parcellation.triangle_split import region_area_fractions
from rv_parcellation.core.sidebar.framing import camera_framing, narrower_field_of_view, surface_camera


def test_the_narrower_field_of_view_follows_the_image_shape():
    # 90° across 1920 px: across 1080 px, 2 atan(1080 / 1920)
    assert narrower_field_of_view(np.pi / 2, 1920, 1920, 1080) == pytest.approx(2 * np.arctan(1080 / 1920))
    assert narrower_field_of_view(0.7, 600, 800, 600) == pytest.approx(0.7)  # fitted on the shorter side
    # Blender's angle_y for a 36 x 24 mm sensor overstated a 16:9 render's vertical view: a corner of the
    # TomTec box fell outside the frame once the camera looked from another side
    assert narrower_field_of_view(0.691, 1920, 1920, 1080) < 0.691 * 24 / 36


def test_every_corner_lies_inside_the_cone_of_view_from_any_direction():
    rng = np.random.default_rng(3)
    corners = rng.uniform(-40, 60, (8, 3))
    fov = 0.6
    for direction in rng.normal(size=(5, 3)):
        framing = camera_framing(corners, fov, direction, up=(0.0, 0.0, 1.0))
        axis = framing.target_mm - framing.location_mm
        rays = corners - framing.location_mm
        angle = np.arccos(rays @ axis / np.linalg.norm(rays, axis=1) / np.linalg.norm(axis))
        assert angle.max() < 0.5 * fov
        assert abs(framing.up @ axis) < 1e-9 and framing.up @ [0, 0, 1] > 0
        depth = rays @ axis / np.linalg.norm(axis)
        assert framing.clip_start_mm < depth.min() and depth.max() < framing.clip_end_mm


def _seen_shares(v, f, regions, direction):
    tri = v[f]
    seen = np.maximum(0.5 * np.cross(tri[:, 1] - tri[:, 0], tri[:, 2] - tri[:, 0]) @ direction, 0.0)
    return np.bincount(regions, weights=seen, minlength=3) / seen.sum()


def test_the_camera_looks_along_the_thinnest_axis_apex_down_from_the_side_showing_every_region():
    """The camera had looked from a fixed world direction (0, -1, 0.35): in scanner coordinates that shows
    whatever it meets (on 15 real TomTec ED frames the smallest region had a median 19%, down to 11%, of the
    seen area; from the chosen side a median 30%, at least 24%). On the hard beat: each region >= 20%."""
    frames, faces, _, _ = hard_beat(n_frames=3)
    s = prepare_surface(frames[0], faces, "auto")
    framing = surface_camera(s.vertices_mm, s.faces, s.landmarks, 0.6)
    direction = framing.location_mm - framing.target_mm
    direction /= np.linalg.norm(direction)
    frame = view_frame(s.vertices_mm, s.landmarks.apex)
    assert abs(abs(direction @ frame[2]) - 1.0) < 1e-9  # along the thinnest axis, as the figures' views
    apex = s.vertices_mm[s.landmarks.apex].mean(axis=0)
    assert framing.up @ (apex - s.vertices_mm.mean(axis=0)) < 0  # the apex at the bottom
    result = parcellate_surface(s.vertices_mm, s.faces, s.landmarks)
    regions = np.argmax(region_area_fractions(result.distances.as_columns(), s.faces), axis=1)
    chosen, other = (_seen_shares(s.vertices_mm, s.faces, regions, d) for d in (direction, -direction))
    assert chosen.min() >= 0.2 and chosen.min() > other.min(), (chosen, other)
    fixed = np.array([0.0, -1.0, 0.35]) / np.linalg.norm([0.0, -1.0, 0.35])
    assert chosen.min() > _seen_shares(s.vertices_mm, s.faces, regions, fixed).min()

"""Tests of core/landmarks.py: validation, JSON files, presets, detection from two capped valve holes."""
from __future__ import annotations

import json

import numpy as np
import pytest

from rv_parcellation.core.inputs.landmark_detection import detect_landmarks
from rv_parcellation.core.landmarks import (
    LANDMARK_NAMES,
    PRESET_DIR,
    LandmarkError,
    Landmarks,
    landmarks_preset,
    load_landmarks_json,
    read_landmarks_json,
    remap_landmarks,
    save_landmarks_json,
    validate_landmarks,
)
from rv_parcellation.core.mesh.repair import repair_surface
from rv_parcellation.core.parcellation.geodesics import geodesic_distance_mm

try:  # the surface builders live in the sibling test module
    from .test_repair import HOLES, RADIUS_MM, cube_patches, read_shared_mesh, sphere, sphere_with_holes
except ImportError:
    from support.shapes import HOLES, RADIUS_MM, cube_patches, read_shared_mesh, sphere, sphere_with_holes

TOMTEC_PRESET = "tomtec_rv_938"


def make(apex, tricuspid, pulmonary) -> Landmarks:
    return Landmarks(*(np.asarray(x, dtype=np.int64) for x in (apex, tricuspid, pulmonary)))


# --- validation ----------------------------------------------------------------------------------------

def test_valid_landmarks_pass():
    validate_landmarks(make([9], [0, 1, 2], [5, 6]), 10)


def test_empty_set_refused():
    with pytest.raises(LandmarkError, match="landmark set 'apex' is empty"):
        validate_landmarks(make([], [0, 1], [5]), 10)


def test_index_out_of_range_names_set_index_and_count():
    expected = r"'pulmonary' has index 10 out of range for a mesh of 10 vertices \(valid: 0\.\.9"
    with pytest.raises(LandmarkError, match=expected):
        validate_landmarks(make([9], [0, 1], [5, 10]), 10)
    with pytest.raises(LandmarkError, match="'tricuspid' has index -1 out of range"):
        validate_landmarks(make([9], [-1, 1], [5]), 10)


def test_overlapping_sets_refused_with_both_names_and_shared_indices():
    with pytest.raises(LandmarkError, match=r"'tricuspid' and 'pulmonary' share vertices \[2, 3\]"):
        validate_landmarks(make([9], [0, 1, 2, 3], [3, 2, 5]), 10)
    with pytest.raises(LandmarkError, match=r"'apex' and 'tricuspid' share vertices \[1\]"):
        validate_landmarks(make([1], [0, 1], [5]), 10)


def test_non_integer_indices_refused():
    with pytest.raises(LandmarkError, match="integer vertex indices"):
        validate_landmarks(Landmarks(np.array([1.5]), np.array([0]), np.array([2])), 10)


# --- JSON files ----------------------------------------------------------------------------------------

def test_json_round_trip(tmp_path):
    landmarks = make([906], [388, 389, 1], [410, 411])
    path = save_landmarks_json(tmp_path / "lm.json", landmarks)
    loaded = load_landmarks_json(path, n_vertices=938)
    for name in LANDMARK_NAMES:
        assert np.array_equal(getattr(loaded, name), getattr(landmarks, name))
        assert getattr(loaded, name).dtype == np.int64
    assert set(json.loads(path.read_text())) == set(LANDMARK_NAMES)


def test_extra_keys_ignored_and_scalar_apex(tmp_path):
    path = tmp_path / "lm.json"
    path.write_text(json.dumps({"_about": "x", "valve_faces": [1, 2], "apex": 7, "tricuspid": [0, 1],
                                "pulmonary": [2]}))
    loaded = load_landmarks_json(path)
    assert loaded.apex.tolist() == [7] and loaded.tricuspid.tolist() == [0, 1]
    assert read_landmarks_json(path).valve_vertices is None  # 'valve_faces' (face numbers) is not read


def test_valve_vertices_mark_the_faces_they_close(tmp_path):
    """A file's valve_vertices make the faces they close valve faces, through the repair's renumbering."""
    from rv_parcellation.core.inputs.phantom import make_phantom
    from rv_parcellation.core.inputs.prepare import prepare_surface

    p = make_phantom(resolution=20)
    lm = p.landmarks
    assert p.valve_faces.sum() > 20  # the phantom closes its valves with caps
    cap_vertices = np.unique(p.faces[p.valve_faces])
    path = tmp_path / "lm.json"
    path.write_text(json.dumps({"apex": lm.apex.tolist(), "tricuspid": lm.tricuspid.tolist(),
                                "pulmonary": lm.pulmonary.tolist(), "valve_vertices": cap_vertices.tolist()}))
    prepared = prepare_surface(p.ed_vertices_mm, p.faces, str(path))
    assert np.array_equal(prepared.valve_faces, p.valve_faces)
    assert any(line.startswith(f"valves: {p.valve_faces.sum()} faces") for line in prepared.report)
    # without them the closed phantom has no valve faces: nothing else marks its caps
    path.write_text(json.dumps({k: getattr(lm, k).tolist() for k in ("apex", "tricuspid", "pulmonary")}))
    assert not prepare_surface(p.ed_vertices_mm, p.faces, str(path)).valve_faces.any()


def test_missing_set_and_bad_values_refused(tmp_path):
    path = tmp_path / "lm.json"
    path.write_text(json.dumps({"apex": [1], "tricuspid": [2]}))
    with pytest.raises(LandmarkError, match="has no 'pulmonary' set"):
        load_landmarks_json(path)
    path.write_text(json.dumps({"apex": [1], "tricuspid": ["a"], "pulmonary": [3]}))
    with pytest.raises(LandmarkError, match="'tricuspid' in lm.json must be a list of 0-based vertex indices"):
        load_landmarks_json(path)
    with pytest.raises(LandmarkError, match="does not exist"):
        load_landmarks_json(tmp_path / "none.json")


def test_file_checked_against_mesh(tmp_path):
    path = save_landmarks_json(tmp_path / "lm.json", make([20], [0, 1], [5]))
    with pytest.raises(LandmarkError, match="index 20 out of range for a mesh of 10 vertices"):
        load_landmarks_json(path, n_vertices=10)
    with pytest.raises(LandmarkError, match="index 20 out of range for a mesh of 10 vertices"):
        load_landmarks_json(path, vertices_mm=np.zeros((10, 3)))


def test_points_snapped_to_nearest_vertex(tmp_path):
    v, _ = sphere()
    rng = np.random.default_rng(1)
    wanted = {"apex": [3], "tricuspid": [10, 11, 12], "pulmonary": [400, 401]}
    offsets = {name: 0.3 * rng.normal(size=(len(idx), 3)) for name, idx in wanted.items()}
    data = {name: {"points_mm": (v[idx] + offsets[name]).tolist()} for name, idx in wanted.items()}
    data["apex"] = wanted["apex"]  # sets may mix indices and points
    path = tmp_path / "points.json"
    path.write_text(json.dumps(data))
    loaded = read_landmarks_json(path, vertices_mm=v)
    for name, idx in wanted.items():
        assert getattr(loaded.landmarks, name).tolist() == idx
    assert set(loaded.snap_distance_mm) == {"tricuspid", "pulmonary"}
    np.testing.assert_allclose(loaded.snap_distance_mm["tricuspid"], np.linalg.norm(offsets["tricuspid"], axis=1))
    assert any(line.startswith("tricuspid: snapped 3 points to 3 vertices") for line in loaded.report)
    with pytest.raises(LandmarkError, match="pass the mesh vertices"):
        load_landmarks_json(path)


def test_point_far_from_the_mesh_refused(tmp_path):
    v, _ = sphere()
    far = v[5] * (1 + 10.0 / RADIUS_MM)  # 10 mm outside the sphere
    path = tmp_path / "far.json"
    path.write_text(json.dumps({"apex": {"points_mm": [far.tolist()]}, "tricuspid": [1], "pulmonary": [2]}))
    with pytest.raises(LandmarkError, match=r"'apex' in far.json: 1 of 1 points lie farther than 5 mm"):
        load_landmarks_json(path, vertices_mm=v)
    assert load_landmarks_json(path, vertices_mm=v, max_snap_mm=11.0).apex.tolist() == [5]


def test_remap_to_repaired_numbering():
    v, f = cube_patches()
    result = repair_surface(v, f)
    landmarks = make([6], [31, 32], [106, 107])  # inside the patches (corners and edges are shared)
    mapped = remap_landmarks(landmarks, result.vertex_map)
    for name in LANDMARK_NAMES:
        np.testing.assert_allclose(
            np.unique(result.vertices_mm[getattr(mapped, name)], axis=0),
            np.unique(v[getattr(landmarks, name)], axis=0),
            atol=1e-6,
        )


# --- presets -------------------------------------------------------------------------------------------

def test_tomtec_preset_sizes():
    preset = landmarks_preset(TOMTEC_PRESET, n_vertices=938)
    assert (preset.apex.size, preset.tricuspid.size, preset.pulmonary.size) == (1, 30, 27)
    for name in LANDMARK_NAMES:
        assert getattr(preset, name).max() < 938
    data = json.loads((PRESET_DIR / f"{TOMTEC_PRESET}.json").read_text())
    # The shared landmarks.json calls its 116 valve cap vertices "valve_faces"; the preset names them.
    assert len(data["valve_vertices"]) == 116 and max(data["valve_vertices"]) < 938
    assert len(data["valve_faces"]) == 171 and max(data["valve_faces"]) < 1872
    assert set(preset.tricuspid.tolist()) | set(preset.pulmonary.tolist()) <= set(data["valve_vertices"])
    assert "938" in data["_about"]


def test_preset_on_another_mesh_size_refused():
    with pytest.raises(LandmarkError, match="938-vertex topology, this mesh has 940 vertices"):
        landmarks_preset(TOMTEC_PRESET, n_vertices=940)


def test_unknown_preset_lists_available():
    with pytest.raises(LandmarkError, match=f"no landmark preset 'nope': available are .*{TOMTEC_PRESET}"):
        landmarks_preset("nope")


def test_preset_on_shared_tomtec_surface():
    v, f = read_shared_mesh("synthetic_ed.vtk")
    preset = landmarks_preset(TOMTEC_PRESET, n_vertices=len(v))
    data = json.loads((PRESET_DIR / f"{TOMTEC_PRESET}.json").read_text())
    assert len(f) == data["n_faces"]
    # valve_faces are exactly the faces whose vertices are all valve vertices ...
    inside = np.flatnonzero(np.all(np.isin(f, data["valve_vertices"]), axis=1))
    assert inside.tolist() == data["valve_faces"]
    # ... and each annulus ring is the boundary of its cap.
    cap = np.asarray(f)[data["valve_faces"]]
    edges = np.sort(np.concatenate([cap[:, [0, 1]], cap[:, [1, 2]], cap[:, [2, 0]]]), axis=1)
    unique, counts = np.unique(edges, axis=0, return_counts=True)
    rim = set(unique[counts == 1].ravel().tolist())
    assert rim == set(preset.tricuspid.tolist()) | set(preset.pulmonary.tolist())
    assert preset.apex[0] not in set(data["valve_vertices"])


# --- detection -----------------------------------------------------------------------------------------

def test_detected_from_two_holes():
    v, f, rings = sphere_with_holes()
    surface = repair_surface(v, f)
    detected = detect_landmarks(surface.vertices_mm, surface.faces, surface.holes)
    lm = detected.landmarks
    large = next(h for h in surface.holes if h.n_boundary_vertices == HOLES[0][3])
    small = next(h for h in surface.holes if h.n_boundary_vertices == HOLES[1][3])
    assert set(lm.tricuspid.tolist()) == set(surface.vertex_map[rings[0]].tolist()) | {large.centre_vertex}
    assert set(lm.pulmonary.tolist()) == set(surface.vertex_map[rings[1]].tolist()) | {small.centre_vertex}
    assert lm.apex.size == 1
    # Both holes are near the north pole: the farthest point is near the south pole.
    apex_mm = surface.vertices_mm[lm.apex[0]]
    assert apex_mm[2] < -0.95 * RADIUS_MM
    d = geodesic_distance_mm(surface.vertices_mm, surface.faces, np.concatenate([lm.tricuspid, lm.pulmonary]))
    assert d[lm.apex[0]] == d.max()
    expected = "tricuspid and pulmonary valves: the larger and the smaller hole (25.4 and 14.5 mm across)"
    assert detected.report[0] == expected
    assert not any(line.startswith("warning") for line in detected.report)


def test_similar_holes_warned():
    holes = ((30.0, 0.0, 15.0, 24), (30.0, 180.0, 14.0, 24))
    v, f, _ = sphere_with_holes(holes=holes)
    surface = repair_surface(v, f)
    detected = detect_landmarks(surface.vertices_mm, surface.faces, surface.holes)
    # Two holes of similar size, equally far from the centroid of a sphere: neither cue decides.
    warning = next(line for line in detected.report if line.startswith("warning:"))
    assert warning.startswith("warning: tricuspid and pulmonary are uncertain: the holes have similar sizes")
    assert "--landmarks FILE.json" in warning


def open_valves(vertices, faces, valve_faces):
    keep = np.ones(len(faces), dtype=bool)
    keep[valve_faces] = False
    return repair_surface(vertices, np.asarray(faces)[keep])


def test_similar_holes_told_apart_by_the_centroid_on_the_shared_tomtec_frames(shared_data):
    truth = json.loads((shared_data / "tomtec_synthetic" / "landmarks.json").read_text())
    for frame in ("ed", "es"):
        v, f = read_shared_mesh(f"synthetic_{frame}.vtk")
        surface = open_valves(v, f, truth["valve_faces"])
        diameters = sorted(h.diameter_mm for h in surface.holes)
        assert diameters[1] < 1.15 * diameters[0]  # size alone cannot tell them apart (it would swap them)
        detected = detect_landmarks(surface.vertices_mm, surface.faces, surface.holes)
        for name in ("tricuspid", "pulmonary"):
            ring = set(surface.vertex_map[truth[name]].tolist())
            assert ring <= set(getattr(detected.landmarks, name).tolist()), (frame, name)
        assert detected.report[0].startswith("tricuspid valve: the hole nearer the cavity's centroid")
        assert not any(line.startswith("warning") for line in detected.report)


@pytest.mark.parametrize("tricuspid_mm, pulmonary_mm", [(30.0, 30.0), (26.0, 30.0)])
def test_phantom_with_equal_or_inverted_valve_sizes(tricuspid_mm, pulmonary_mm):
    from rv_parcellation.core.inputs.phantom import PhantomShape, make_phantom

    phantom = make_phantom(shape=PhantomShape(tricuspid_diameter_mm=tricuspid_mm, pulmonary_diameter_mm=pulmonary_mm))
    surface = open_valves(phantom.ed_vertices_mm, phantom.faces, np.flatnonzero(phantom.valve_faces))
    detected = detect_landmarks(surface.vertices_mm, surface.faces, surface.holes)
    ring = set(surface.vertex_map[phantom.tricuspid_ring].tolist())
    assert ring <= set(detected.landmarks.tricuspid.tolist())


@pytest.mark.parametrize("n_holes", [0, 1])
def test_detection_needs_two_holes(n_holes):
    if n_holes == 0:
        v, f = sphere()
    else:
        v, f, _ = sphere_with_holes(holes=HOLES[:1])
    surface = repair_surface(v, f)
    assert len(surface.holes) == n_holes
    with pytest.raises(LandmarkError, match=f"found {n_holes} open valve holes.*landmarks must be given"):
        detect_landmarks(surface.vertices_mm, surface.faces, surface.holes)


# --- hostile landmark files: one-line LandmarkError naming the key, never a traceback --------------------

@pytest.mark.parametrize("text, pattern", [
    ('{"n_vertices": [938], "apex": [1], "tricuspid": [2], "pulmonary": [3]}', r"key 'n_vertices' in lm\.json must"),
    ('{"n_vertices": {"a": 1}, "apex": [1], "tricuspid": [2], "pulmonary": [3]}', r"key 'n_vertices'"),
    ('{"n_vertices": 1e400, "apex": [1], "tricuspid": [2], "pulmonary": [3]}', r"key 'n_vertices' .* it is 'Infinity'"),
    ('{"n_vertices": true, "apex": [1], "tricuspid": [2], "pulmonary": [3]}', r"key 'n_vertices'"),
    ('{"apex": {"points_mm": {"x": 1}}, "tricuspid": [2], "pulmonary": [3]}', r"'apex' in lm\.json: points_mm must"),
    ('{"apex": {"points_mm": [[1, 2]]}, "tricuspid": [2], "pulmonary": [3]}', r"'apex' in lm\.json: points_mm must"),
    ('{"apex": {"points_mm": [[1, 2, NaN]]}, "tricuspid": [2], "pulmonary": [3]}', r"points_mm must be .* numbers"),
    ('{"apex": {"point": [[1, 2, 3]]}, "tricuspid": [2], "pulmonary": [3]}', r"only key allowed is 'points_mm'"),
    ('{"apex": [9223372036854775808], "tricuspid": [2], "pulmonary": [3]}', r"'apex' in lm\.json has index "
                                                                          r"'9223372036854775808', which no mesh"),
    ('{"apex": [1e30], "tricuspid": [2], "pulmonary": [3]}', r"'apex' .* has index '1e\+30', which no mesh has"),
    ('{"apex": [-1], "tricuspid": [2], "pulmonary": [3]}', r"'apex' has index -1 out of range"),
    ('{"apex": [[1]], "tricuspid": [2], "pulmonary": [3]}', r"'apex' in lm\.json must be a list of 0-based"),
    ('{"apex": [true], "tricuspid": [2], "pulmonary": [3]}', r"'apex' in lm\.json must be a list .* holds 'true'"),
    ('{"apex": "906", "tricuspid": [2], "pulmonary": [3]}', r"'apex' in lm\.json must be a list .* holds '906'"),
    ('{"apex": [1], "tricuspid": [2], "pulmonary": [3], "valve_vertices": [4, 10]}',
     r"'valve_vertices' in lm\.json has index 10, outside the mesh's 10 vertices"),
    ('{"apex": [1], "tricuspid": [2], "pulmonary": [3], "valve_vertices": {"points_mm": []}}',
     r"'valve_vertices' in lm\.json must be a list of 0-based vertex indices"),
    ('[1, 2, 3]', r"must hold a JSON object"),
    ("[" * 100_000 + "]" * 100_000, r"nests lists or objects too deeply|is not valid JSON"),
    ('{"apex": [1], "tricuspid": [2], "pulmonary": [3]', r"is not valid JSON"),
])
def test_hostile_landmark_files_give_one_line(tmp_path, text, pattern):
    path = tmp_path / "lm.json"
    path.write_text(text, encoding="utf-8")
    with pytest.raises(LandmarkError, match=pattern) as raised:
        read_landmarks_json(path, vertices_mm=np.zeros((10, 3)))
    assert "\n" not in str(raised.value) and len(str(raised.value)) < 400


def test_utf16_and_byte_order_marked_files_are_read(tmp_path):
    text = '{"apex": [1], "tricuspid": [2, 3], "pulmonary": [4]}'
    for encoding in ("utf-16", "utf-8-sig", "utf-32"):
        path = tmp_path / f"lm-{encoding}.json"
        path.write_text(text, encoding=encoding)
        assert load_landmarks_json(path, n_vertices=10).tricuspid.tolist() == [2, 3]
    latin = b'{"apex": [1], "tricuspid": [2], "pulmonary": [3], "_about": "\xe9\xff\xfe"}'
    (tmp_path / "latin.json").write_bytes(latin)
    with pytest.raises(LandmarkError, match="not UTF-8"):
        load_landmarks_json(tmp_path / "latin.json")


def test_a_preset_name_is_never_a_path():
    with pytest.raises(LandmarkError, match="no landmark preset '../landmarks/tomtec_rv_938'"):
        landmarks_preset("../landmarks/tomtec_rv_938")


def test_sets_that_meet_once_coincident_vertices_merge_are_refused():
    v, f = sphere()
    vertices = np.vstack([v, v[10]])  # vertex 500 duplicates vertex 10 (a seam) ...
    faces = f.copy()
    k = np.flatnonzero(np.any(f == 10, axis=1))[0]
    faces[k][faces[k] == 10] = 500  # ... and one face uses it: the repair merges it into 10
    with pytest.raises(LandmarkError, match=r"after the repair merged coincident vertices, landmark sets 'apex' and "
                                            r"'tricuspid' share vertices \[10\]"):
        remap_landmarks(make([500], [10, 11], [200]), repair_surface(vertices, faces).vertex_map)

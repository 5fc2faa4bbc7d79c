"""The shared TomTec frames against the reference regional volumes (../shared/data/README.md)."""
import numpy as np
import pytest

from rv_parcellation.core.io import read_mesh, read_tomtec_zip
from rv_parcellation.core.landmarks import landmarks_preset
from rv_parcellation.core.parcellation.clipping import REGIONS
from rv_parcellation.core.parcellation.cycle import parcellate_ed_es
from rv_parcellation.core.parcellation.single_frame import parcellate

REFERENCE_ML = {"ed": (11.99, 7.16, 4.68), "es": (26.87, 12.37, 11.83)}


@pytest.fixture(scope="module")
def tomtec(request):
    from support.shapes import SHARED_DATA

    folder = SHARED_DATA / "tomtec_synthetic"
    if not folder.is_dir():
        pytest.skip(f"shared TomTec test data not found at {folder} (a fresh checkout has no ../shared)")
    ed, es = (read_mesh(folder / f"synthetic_{f}.vtk") for f in ("ed", "es"))
    sequence = read_tomtec_zip(folder / "synthetic.UCD.data.zip")
    landmarks = landmarks_preset("tomtec_rv_938", n_vertices=len(ed.vertices_mm))
    return ed, es, sequence, landmarks, parcellate_ed_es(ed.vertices_mm, es.vertices_mm, ed.faces, landmarks)


def volumes(result):
    return np.array([result.volumes_ml[r] for r in REGIONS])


@pytest.mark.parametrize("frame", ["ed", "es"])
def test_regional_volumes_match_the_reference_within_one_percent(tomtec, frame):
    *_, result = tomtec
    r = getattr(result, frame)
    np.testing.assert_allclose(volumes(r), REFERENCE_ML[frame], rtol=0.01)
    assert volumes(r).sum() == pytest.approx(r.enclosed_volume_ml, rel=2e-3)


def test_the_vtk_pair_and_the_ucd_zip_give_identical_results(tomtec):
    ed, es, sequence, landmarks, result = tomtec
    assert np.array_equal(sequence.faces, ed.faces)
    np.testing.assert_allclose(sequence.frames_mm[sequence.ed_index], ed.vertices_mm, atol=1e-4)
    np.testing.assert_allclose(sequence.frames_mm[sequence.es_index], es.vertices_mm, atol=1e-4)
    # Same volume meshes (fTetWild is not deterministic between runs), frames from the zip.
    from_zip_ed = parcellate(sequence.frames_mm[sequence.ed_index], sequence.faces, landmarks,
                             volume_mesh=result.ed.volume_mesh)
    from_zip_es = parcellate(sequence.frames_mm[sequence.es_index], sequence.faces,
                             distances=from_zip_ed.distances, volume_mesh=result.es.volume_mesh)
    np.testing.assert_allclose(volumes(from_zip_ed), volumes(result.ed), rtol=1e-5)
    np.testing.assert_allclose(volumes(from_zip_es), volumes(result.es), rtol=1e-5)


def test_es_uses_the_ed_distances_by_correspondence(tomtec):
    *_, result = tomtec
    assert result.es.distances is result.ed.distances
    ef = result.ejection_fraction_percent
    expected = [100 * (a - b) / a for a, b in zip(REFERENCE_ML["ed"], REFERENCE_ML["es"])]
    np.testing.assert_allclose([ef[r] for r in REGIONS], expected, atol=2.5)


def test_loading_the_zip_picks_frames_landmarks_and_valve_faces_from_the_preset(tomtec):
    from support.shapes import SHARED_DATA

    from rv_parcellation.core.inputs.subject import load_subject
    from rv_parcellation.core.landmarks import preset_valve_vertices, valve_faces_from_vertices

    subject = load_subject(SHARED_DATA / "tomtec_synthetic" / "synthetic.UCD.data.zip")
    assert (subject.ed_time_ms, subject.es_time_ms) == (0.0, 350.0)
    assert np.array_equal(np.flatnonzero(subject.valve_faces), np.arange(1701, 1872))
    # the valve faces close the two annulus rings: the border of the valve patches is the rings
    patch = subject.faces[subject.valve_faces]
    edges = np.sort(np.concatenate([patch[:, [0, 1]], patch[:, [1, 2]], patch[:, [2, 0]]]), axis=1)
    unique, counts = np.unique(edges, axis=0, return_counts=True)
    ring = np.concatenate([subject.landmarks.tricuspid, subject.landmarks.pulmonary])
    assert set(unique[counts == 1].ravel().tolist()) == set(ring.tolist())
    # The preset marks valve faces by their vertices, so the face order does not matter.
    order = np.random.default_rng(0).permutation(len(subject.faces))
    shuffled = valve_faces_from_vertices(preset_valve_vertices("tomtec_rv_938"), subject.faces[order])
    assert np.array_equal(np.flatnonzero(shuffled), np.sort(np.argsort(order)[1701:1872]))
    # The shared landmarks file lists the same valve vertices: given as --landmarks, it marks the same faces.
    from_file = load_subject(SHARED_DATA / "tomtec_synthetic" / "synthetic_ed.vtk",
                             landmarks=str(SHARED_DATA / "tomtec_synthetic" / "landmarks.json"))
    assert np.array_equal(np.flatnonzero(from_file.valve_faces), np.arange(1701, 1872))


@pytest.mark.parametrize("spec", ["tomtec", "auto"])
def test_the_preset_still_fits_after_the_repair_drops_an_extra_degenerate_face(tomtec, spec):
    from rv_parcellation.core.inputs.prepare import prepare_surface

    ed, *_ = tomtec
    v, f = ed.vertices_mm, ed.faces
    faces = np.vstack([f[:500], [[f[0, 0], f[0, 0], f[0, 1]]], f[500:]])  # one extra face, inserted mid-list
    prepared = prepare_surface(v, faces, spec)
    assert prepared.preset == "tomtec_rv_938"
    assert any("dropped 1 face with a repeated vertex" in line for line in prepared.report)
    assert np.array_equal(np.flatnonzero(prepared.valve_faces), np.arange(1701, 1872))
    reference = landmarks_preset("tomtec_rv_938", n_vertices=len(v))
    assert np.array_equal(prepared.landmarks.tricuspid, np.sort(reference.tricuspid))

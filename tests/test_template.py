"""The template ("registration") partition: Procrustes mean shape, distances carried by correspondence."""
from __future__ import annotations

from dataclasses import replace

import numpy as np
import pytest
from support.shapes import rotation

from rv_parcellation.core.errors import LandmarkError, SurfaceError
from rv_parcellation.core.inputs.phantom import make_phantom
from rv_parcellation.core.parcellation.clipping import REGIONS
from rv_parcellation.core.reproducibility.template import (
    TemplateSurface,
    build_template,
    generalised_procrustes,
    register_to_template,
    template_partition,
)


@pytest.fixture(scope="module")
def phantom():
    return make_phantom(resolution=24)


def similar(v, angles, scale, shift):
    return scale * v @ rotation(angles).T + shift


def test_a_template_of_copies_of_one_surface_is_that_surface(phantom):
    v = phantom.ed_vertices_mm
    copies = np.stack([v, similar(v, (0.3, 1.0, -2.0), 1.3, [5, 0, 1]), similar(v, (2.0, -0.4, 0.1), 0.8, [0, 9, 0])])
    mean, iterations = generalised_procrustes(copies)
    assert np.abs(mean - v).max() < 1e-9 * np.abs(v).max()
    assert iterations <= 3


def test_the_procrustes_mean_of_two_shapes_lies_between_them(phantom):
    ed, es = phantom.ed_vertices_mm, phantom.es_vertices_mm
    mean, _ = generalised_procrustes(np.stack([ed, similar(es, (0.5, 0.2, 0.0), 1.1, [3, 3, 3])]))
    gap = np.linalg.norm(ed - es, axis=1).mean()
    assert np.linalg.norm(mean - ed, axis=1).mean() < 0.75 * gap


def test_the_template_partition_scales_exactly_with_the_subject(phantom):
    template = build_template(np.stack([phantom.ed_vertices_mm, phantom.es_vertices_mm]), phantom.faces,
                              phantom.landmarks)
    subject = phantom.ed_vertices_mm
    reference = template_partition(subject, phantom.faces, template.distances)
    moved = similar(subject, (0.7, -0.2, 1.4), 1.2, [10.0, -4.0, 2.0])
    # the same tetrahedra moved with the subject, so that fTetWild's run-to-run noise does not enter
    mesh = reference.volume_mesh.with_points(similar(reference.volume_mesh.points_mm, (0.7, -0.2, 1.4), 1.2,
                                                     [10.0, -4.0, 2.0]))
    result = template_partition(moved, phantom.faces, template.distances, volume_mesh=mesh)
    for r in REGIONS:
        assert result.volumes_ml[r] == pytest.approx(1.2**3 * reference.volumes_ml[r], rel=1e-9), r
    other = make_phantom(resolution=20)
    with pytest.raises(SurfaceError, match="give the template surface"):
        template_partition(other.ed_vertices_mm, other.faces, template.distances)


@pytest.fixture(scope="module")
def template(phantom):
    return build_template(np.stack([phantom.ed_vertices_mm, phantom.es_vertices_mm]), phantom.faces,
                          phantom.landmarks)


def test_a_moved_scaled_copy_in_another_face_order_is_registered_exactly(template):
    surface = TemplateSurface(template.vertices_mm, template.faces, template.distances)
    angles, scale, shift = (0.4, -1.1, 2.5), 1.25, [30.0, -12.0, 4.0]
    subject = similar(template.vertices_mm, angles, scale, shift)
    faces = np.roll(template.faces, 7, axis=0)  # another topology as far as the faces tell
    registration = register_to_template(subject, faces, template.landmarks, surface)
    assert registration.scale == pytest.approx(1.0 / scale, rel=1e-6)
    np.testing.assert_allclose(registration.rotation, rotation(angles), atol=1e-6)
    np.testing.assert_allclose(registration.distances.as_columns(), scale * template.distances.as_columns(),
                               rtol=0, atol=1e-5 * scale * template.distances.as_columns().max())
    assert registration.max_distance_mm < 1e-5

    by_correspondence = template_partition(template.vertices_mm, template.faces, surface)
    mesh = by_correspondence.volume_mesh.with_points(similar(by_correspondence.volume_mesh.points_mm, angles, scale,
                                                             shift))
    registered = template_partition(subject, faces, surface, template.landmarks, volume_mesh=mesh)
    for r in REGIONS:
        assert registered.volumes_ml[r] == pytest.approx(scale**3 * by_correspondence.volumes_ml[r], rel=1e-5), r


def test_a_remeshed_subject_is_registered_within_the_remeshing(template):
    from rv_parcellation.core.mesh.remesh import remesh
    from rv_parcellation.core.mesh.volume import enclosed_volume_ml
    from rv_parcellation.core.reproducibility.landmark_transfer import transfer_landmarks

    surface = TemplateSurface(template.vertices_mm, template.faces, template.distances)
    remeshed = remesh(template.vertices_mm, template.faces, 3.0)
    landmarks = transfer_landmarks(template.landmarks, template.vertices_mm, remeshed.vertices_mm, template.faces,
                                   remeshed.faces)
    scale = 0.8
    subject = similar(remeshed.vertices_mm, (1.2, 0.3, -0.5), scale, [-8.0, 5.0, 20.0])
    registration = register_to_template(subject, remeshed.faces, landmarks, surface)
    assert registration.scale == pytest.approx(1.0 / scale, rel=2e-3)
    assert registration.mean_distance_mm < 0.1 * 3.0 * scale  # within a small part of an edge
    result = template_partition(subject, remeshed.faces, surface, landmarks)
    reference = template_partition(template.vertices_mm, template.faces, surface)
    remeshing = enclosed_volume_ml(remeshed.vertices_mm, remeshed.faces) / enclosed_volume_ml(template.vertices_mm,
                                                                                           template.faces)
    for r in REGIONS:
        expected = scale**3 * remeshing * reference.volumes_ml[r]
        assert result.volumes_ml[r] == pytest.approx(expected, rel=0.02), r
    with pytest.raises(LandmarkError, match="landmarks"):
        template_partition(subject, remeshed.faces, surface)


def test_rvparc_template_and_parcellate_with_it(phantom, tmp_path, capsys):
    import json

    from support.shapes import write_phantom_pair

    from rv_parcellation.core.cli import main
    from rv_parcellation.core.reproducibility.template import read_template_distances

    ed, es, lm = write_phantom_pair(tmp_path, phantom)
    assert main(["template", str(ed), str(es), "--landmarks", str(lm), "--out", str(tmp_path / "t")]) == 0
    template_file = tmp_path / "t" / "template.vtk"
    distances = read_template_distances(template_file)
    expected = build_template(np.stack([phantom.ed_vertices_mm, phantom.es_vertices_mm]), phantom.faces,
                              phantom.landmarks).distances
    np.testing.assert_allclose(distances.apex_mm, expected.apex_mm, atol=1e-9)
    out = tmp_path / "p"
    assert main(["parcellate", str(ed), str(es), "--template", str(template_file), "--landmarks", str(lm),
                 "--out", str(out)]) == 0
    summary = json.loads((out / "result.json").read_text())
    assert summary["distances"] == "template" and summary["ejection_fraction_percent"]["total"] > 30
    enclosed = [f["enclosed_ml"] for f in summary["frames"]]
    assert [f["sum_ml"] for f in summary["frames"]] == pytest.approx(enclosed, rel=2e-3)
    capsys.readouterr()
    assert main(["parcellate", str(ed), "--template", str(ed), "--landmarks", str(lm)]) == 2
    assert "is not a template" in capsys.readouterr().err
    # A surface of another topology (the phantom at another resolution) is registered to the template.
    other = make_phantom(resolution=20)
    (tmp_path / "other").mkdir()
    other_ed, _, other_lm = write_phantom_pair(tmp_path / "other", other)
    registered = tmp_path / "r"
    assert main(["parcellate", str(other_ed), "--template", str(template_file), "--landmarks", str(other_lm),
                 "--out", str(registered)]) == 0
    frame = json.loads((registered / "result.json").read_text())["frames"][0]
    assert frame["sum_ml"] == pytest.approx(frame["enclosed_ml"], rel=2e-3)
    from rv_parcellation.core.reproducibility.template import read_template

    api = template_partition(other.ed_vertices_mm, other.faces, read_template(template_file), other.landmarks)
    for region in REGIONS:  # the command line registers as the API does (fTetWild's spread apart)
        assert frame[f"{region}_ml"] == pytest.approx(api.volumes_ml[region], rel=5e-3), region


def test_a_template_of_a_surface_and_its_mirror_image_is_refused(phantom):
    from rv_parcellation.core.errors import FrameError

    v = phantom.ed_vertices_mm
    mirrored = v * [-1.0, 1.0, 1.0]  # same faces: encloses a negative volume
    with pytest.raises(FrameError, match="mirrored"):
        build_template(np.stack([v, mirrored]), phantom.faces, phantom.landmarks)


def test_a_template_whose_apex_distance_is_nowhere_zero_is_refused(phantom, tmp_path, capsys):
    from support.shapes import write_phantom_pair

    from rv_parcellation.core.cli import main
    from rv_parcellation.core.io import write_vtk_polydata

    template = build_template(np.stack([phantom.ed_vertices_mm]), phantom.faces, phantom.landmarks)
    d = template.distances
    edited = tmp_path / "edited.vtk"
    write_vtk_polydata(edited, template.vertices_mm, template.faces,
                       point_data={"d_t_mm": d.tricuspid_mm, "d_p_mm": d.pulmonary_mm, "d_a_mm": d.apex_mm + 5.0})
    ed, _, lm = write_phantom_pair(tmp_path, phantom)
    assert main(["parcellate", str(ed), "--template", str(edited), "--landmarks", str(lm)]) == 2  # same topology
    assert "d_a_mm is nowhere 0" in capsys.readouterr().err
    with pytest.raises(LandmarkError, match="nowhere 0"):
        template_partition(phantom.ed_vertices_mm, phantom.faces, replace(d, apex_mm=d.apex_mm + 5.0))

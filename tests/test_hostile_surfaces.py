"""Surfaces that are not simple closed surfaces are refused with a clear message, never measured.

Each case of the hardening issue, through repair_surface, parcellate (the Python API), and the command
line; every message is checked.
"""
from __future__ import annotations

import time

import numpy as np
import pytest
from support.shapes import equator_landmarks, uv_sphere

from rv_parcellation.core.cli import main
from rv_parcellation.core.errors import MeshingError, RVParcellationError, SurfaceError
from rv_parcellation.core.io import write_vtk_polydata
from rv_parcellation.core.mesh.repair import repair_surface
from rv_parcellation.core.mesh.surface_checks import check_surface
from rv_parcellation.core.mesh.volume import enclosed_volume_ml
from rv_parcellation.core.parcellation.cycle import parcellate_ed_es
from rv_parcellation.core.parcellation.geodesics import SurfaceDistances
from rv_parcellation.core.parcellation.single_frame import parcellate
from rv_parcellation.core.parcellation.tetrahedralise import VolumeMesh

R = 30.0


@pytest.fixture(scope="module")
def sphere():
    return uv_sphere(R, 48, 24)


def pole_pushed_through(vertices: np.ndarray) -> np.ndarray:
    """The north pole vertex (index 0) moved beyond the south pole: its fan of faces crosses the sphere."""
    v = vertices.copy()
    v[0] = [0.0, 0.0, -1.5 * R]
    return v


def flat_disc(thickness_mm: float, n: int = 32, radius_mm: float = R):
    """A closed 'pillbox' of two discs (fans) joined at the rim; thickness 0 is a doubly covered disc."""
    phi = 2 * np.pi * np.arange(n) / n
    rim = np.column_stack([radius_mm * np.cos(phi), radius_mm * np.sin(phi), np.zeros(n)])
    v = np.vstack([rim, [[0, 0, thickness_mm / 2]], [[0, 0, -thickness_mm / 2]]])
    k = np.arange(n)
    top = np.column_stack([k, (k + 1) % n, np.full(n, n)])
    bottom = np.column_stack([(k + 1) % n, k, np.full(n, n + 1)])
    return v, np.vstack([top, bottom])


def run(capsys, *argv):
    status = main([str(a) for a in argv])
    out, err = capsys.readouterr()
    return status, out, err


# --- self-intersections --------------------------------------------------------------------------------

def test_pole_pushed_through_is_refused_by_repair_check_and_command_line(sphere, tmp_path, capsys):
    v, f = sphere
    bad = pole_pushed_through(v)
    expected = r"intersects itself: \d+ pairs of faces cross \(e\.g\. faces \d+ and \d+ at"
    with pytest.raises(SurfaceError, match=expected):
        repair_surface(bad, f)
    with pytest.raises(SurfaceError, match="the surface intersects itself"):
        check_surface(bad, f)
    with pytest.raises(SurfaceError, match="intersects itself"):
        parcellate(bad, f, equator_landmarks())
    path = tmp_path / "pushed.vtk"
    write_vtk_polydata(path, bad, f)
    status, out, err = run(capsys, "parcellate", path, "--landmarks", "auto")
    assert status == 2 and "intersects itself" in err and err.count("\n") == 1 and out == ""


def test_two_overlapping_spheres_joined_by_a_tube_are_refused():
    # One surface: two spheres of radius 20 mm, centres 30 mm apart (they overlap), each opened at the
    # pole facing the other and joined there by a short tube: connected, closed and manifold, but it
    # passes through itself along a circle of radius 13.2 mm.
    n_lon = 32
    v, f = uv_sphere(20.0, n_lon, 16)
    lower = v + [0.0, 0.0, -15.0]  # north pole (vertex 0) at z = 5
    upper = lower * [1.0, 1.0, -1.0]  # mirrored: its vertex 0 at z = -5, its faces flipped to stay outward
    keep = ~np.any(f == 0, axis=1)
    ring = 1 + np.arange(n_lon)  # the latitude ring round the removed pole, the same (x, y) in both
    n = len(v)
    tube = np.vstack([np.column_stack([ring, np.roll(ring, -1), np.roll(ring, -1) + n]),
                      np.column_stack([ring, np.roll(ring, -1) + n, ring + n])])
    vertices = np.vstack([lower, upper])
    faces = np.vstack([f[keep], f[keep][:, ::-1] + n, tube])
    with pytest.raises(SurfaceError, match=r"intersects itself: (at least )?[1-9]\d* pairs? of faces cross"):
        repair_surface(vertices, faces)


# --- surfaces that enclose no volume -------------------------------------------------------------------

@pytest.mark.parametrize("thickness_mm", [0.0, 1e-3])
def test_flat_or_thin_closed_surface_encloses_no_volume(thickness_mm):
    v, f = flat_disc(thickness_mm)
    with pytest.raises(SurfaceError, match="encloses almost no volume") as raised:
        repair_surface(v, f)
    assert "oriented inward" not in str(raised.value)
    with pytest.raises(SurfaceError, match="encloses almost no volume"):
        check_surface(v, f)


def test_a_thin_but_real_volume_is_accepted():
    v, f = flat_disc(8.0)  # two flat cones 4 mm high: about 19% of the volume of a sphere of their area
    result = repair_surface(v, f)
    polygon_mm2 = 0.5 * 32 * R**2 * np.sin(2 * np.pi / 32)
    assert enclosed_volume_ml(result.vertices_mm, result.faces) == pytest.approx(2 * polygon_mm2 * 4 / 3 / 1000)
    check_surface(v, f)


# --- zero-area faces inside a closed surface -----------------------------------------------------------

def test_zero_area_face_inside_a_closed_surface_is_retriangulated_not_holed(sphere):
    v, f = sphere
    # Split one face's edge a-b at its midpoint m on one side only and close the T-junction with the
    # zero-area face (a, m, b): a closed surface with a zero-area face, as exports have them.
    face = 200
    a, b, c = f[face]
    m = len(v)
    vertices = np.vstack([v, (v[a] + v[b]) / 2])
    faces = np.vstack([np.delete(f, face, axis=0), [[a, m, c], [m, b, c], [a, b, m]]])
    result = repair_surface(vertices, faces)
    assert result.holes == []
    assert any(line.startswith("re-triangulated 1 face of zero area") for line in result.report)
    assert len(result.faces) == len(faces)  # the flat face went, its neighbour became two
    assert enclosed_volume_ml(result.vertices_mm, result.faces) == pytest.approx(enclosed_volume_ml(v, f), rel=1e-12)
    check_surface(result.vertices_mm, result.faces)
    regions = parcellate(result.vertices_mm, result.faces, equator_landmarks())
    assert sum(regions.volumes_ml.values()) == pytest.approx(enclosed_volume_ml(v, f), rel=2e-3)


# --- coordinates, NaN, components through the API ------------------------------------------------------

def test_coordinates_beyond_ten_metres_are_refused_plainly(sphere):
    v, f = sphere
    bad = v.copy()
    bad[7] = [1e200, 0, 0]
    for call in (lambda: repair_surface(bad, f), lambda: check_surface(bad, f)):
        with pytest.raises(SurfaceError, match=r"1 vertices more than 10 m from the origin \(first: vertex 7"):
            call()


def test_nan_vertex_and_two_components_are_named_before_the_geodesics(sphere):
    v, f = sphere
    bad = v.copy()
    bad[5, 2] = np.nan
    with pytest.raises(SurfaceError, match="1 vertices with NaN or infinite coordinates"):
        parcellate(bad, f, equator_landmarks())
    two = np.vstack([v, v + [100.0, 0, 0]])
    with pytest.raises(SurfaceError, match="2 separate components"):
        parcellate(two, np.vstack([f, f + len(v)]), equator_landmarks())


# --- frames that are not repaired on their own ----------------------------------------------------------

@pytest.mark.parametrize("change, message", [
    (lambda v: v * [-1.0, 1.0, 1.0], "the ES frame encloses a negative volume"),
    (lambda v: v * [1.0, 1.0, 1e-6], "the ES frame encloses almost no volume"),
])
def test_mirrored_or_collapsed_es_frame_is_named_as_the_es_frame(sphere, change, message):
    v, f = sphere
    with pytest.raises(SurfaceError, match=message) as raised:
        parcellate_ed_es(v, change(v), f, equator_landmarks())
    if "negative" in message:
        assert "not repaired on their own" in str(raised.value)
        assert "repair_surface flips it" not in str(raised.value)


def test_carried_distances_for_another_vertex_count_are_refused(sphere):
    v, f = sphere
    d = SurfaceDistances(*(np.zeros(len(v) - 1) for _ in range(3)))
    with pytest.raises(RVParcellationError, match="carried distances are for"):
        parcellate(v, f, distances=d)


# --- the safety net after the volume mesh --------------------------------------------------------------

def test_a_volume_mesh_that_does_not_fill_the_surface_is_refused(sphere):
    v, f = sphere
    good = parcellate(v, f, equator_landmarks())
    shrunk = VolumeMesh(good.volume_mesh.points_mm * 0.98, good.volume_mesh.tets)  # 6% less volume
    with pytest.raises(MeshingError, match=r"holds [\d.]+ ml but the surface encloses [\d.]+ ml \(-5\.\d+%"):
        parcellate(v, f, equator_landmarks(), volume_mesh=shrunk)


# --- hostile inputs stay fast ---------------------------------------------------------------------------

def test_clumped_vertices_and_many_components_are_refused_quickly():
    rng = np.random.default_rng(0)
    n = 60_000
    clump = np.vstack([rng.normal(scale=1e-9, size=(n, 3)), [[1000.0, 0, 0]]])
    faces = np.vstack([rng.integers(0, n, size=(n, 3)), [[0, 1, n]]])  # the far vertex sets the tolerance
    start = time.perf_counter()
    with pytest.raises(SurfaceError, match="clumped"):
        repair_surface(clump, faces)
    assert time.perf_counter() - start < 10
    # 20,000 separate triangles: one line naming the count, in well under a second per thousand.
    tri = np.array([[0, 0, 0], [1, 0, 0], [0, 1, 0]], dtype=float)
    k = 20_000
    grid = np.column_stack([np.arange(k) % 150, np.arange(k) // 150, np.zeros(k)]) * 3.0  # 450 x 400 mm
    vertices = (tri[None] + grid[:, None, :]).reshape(-1, 3)
    start = time.perf_counter()
    with pytest.raises(SurfaceError, match="20000 separate components"):
        repair_surface(vertices, np.arange(3 * k).reshape(-1, 3))
    assert time.perf_counter() - start < 10


def test_a_surface_of_collinear_vertices_is_refused_quickly():
    n = 50_000
    vertices = np.column_stack([np.arange(n) * 0.01, np.zeros(n), np.zeros(n)])
    faces = np.sort(np.random.default_rng(1).integers(0, n, (n, 3)), axis=1)
    start = time.perf_counter()
    with pytest.raises(SurfaceError, match=r"faces have zero area \(collinear vertices\): the surface is degenerate"):
        repair_surface(vertices, faces)
    assert time.perf_counter() - start < 5


def test_a_file_cut_off_in_its_faces_is_suspected_of_being_truncated(tmp_path, capsys):
    """A TomTec frame cut after 24 of its 1,872 faces was refused for its landmarks only ('1 open valve holes
    ... match 0 presets'), with no word that most of its vertices are used by no face."""
    from rv_parcellation.core.inputs.phantom import make_phantom
    from rv_parcellation.core.io import write_obj

    p = make_phantom(resolution=16)
    path = tmp_path / "cut.obj"
    write_obj(path, p.ed_vertices_mm, p.faces)
    lines = path.read_text().splitlines()
    first_face = next(k for k, line in enumerate(lines) if line.startswith("f "))
    path.write_text("\n".join(lines[:first_face + 24]) + "\n")
    assert main(["parcellate", str(path), "--out", str(tmp_path / "out")]) == 2
    err = capsys.readouterr().err
    assert err.rstrip().endswith(f"its 24 faces use {len(np.unique(p.faces[:24]))} of its {len(p.ed_vertices_mm)} "
                                 "vertices: is the file truncated? re-export it"), err
    write_obj(path, p.ed_vertices_mm, p.faces)  # whole, with no landmarks to be found: refused without the hint
    assert main(["parcellate", str(path), "--out", str(tmp_path / "out")]) == 2
    err = capsys.readouterr().err
    assert "cannot choose landmarks automatically" in err and "truncated" not in err, err

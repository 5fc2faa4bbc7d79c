"""Mesh readers and writers: round trips, hand-written fixtures of each format flavour, the shared TomTec data,
and the error messages for truncated or malformed files."""
import struct
import zipfile

import numpy as np
import pytest

from rv_parcellation.core.io import (MeshFileError, read_mesh, read_tomtec_zip, write_obj, write_ply,
                                     write_vtk_polydata, write_vtk_tetra)
from rv_parcellation.core.io.vtk import read_vtk_cells
from rv_parcellation.core.volume import enclosed_volume_ml

# A 10 mm cube (1 ml) as 6 outward quads, and its 12 triangles (each quad fanned from its first corner).
CUBE = np.array([[0, 0, 0], [1, 0, 0], [1, 1, 0], [0, 1, 0], [0, 0, 1], [1, 0, 1], [1, 1, 1], [0, 1, 1]]) * 10.0 + 0.1
QUADS = np.array([[0, 3, 2, 1], [4, 5, 6, 7], [0, 1, 5, 4], [1, 2, 6, 5], [2, 3, 7, 6], [3, 0, 4, 7]])
TRIS = np.stack([QUADS[:, [0, 1, 2]], QUADS[:, [0, 2, 3]]], axis=1).reshape(-1, 3)


def rolled(v, f):
    """Triangles as corner coordinates, each rotated to start at its smallest corner, sorted: compares two
    surfaces, windings included, whatever their vertex numbering."""
    out = []
    for tri in np.asarray(v)[np.asarray(f)].round(4).tolist():
        k = tri.index(min(tri))
        out.append(tuple(sum(tri[k:] + tri[:k], [])))
    return sorted(out)


def assert_cube(mesh, tris=TRIS):
    assert rolled(mesh.vertices_mm, mesh.faces) == rolled(CUBE, tris)
    assert enclosed_volume_ml(mesh.vertices_mm, mesh.faces) == pytest.approx(1.0, rel=1e-6)


# --- VTK ---------------------------------------------------------------------------------------------------

def test_vtk_polydata_round_trip(tmp_path):
    rng = np.random.default_rng(0)
    v = rng.normal(size=(8, 3)) * 30
    pd = {"distance mm": rng.random(8), "label": np.arange(8) % 3, "frame": rng.random((8, 3))}
    cd = {"region": np.arange(12) % 4, "area": rng.random(12)}
    write_vtk_polydata(tmp_path / "s.vtk", v, TRIS, pd, cd)
    mesh = read_mesh(tmp_path / "s.vtk")
    np.testing.assert_array_equal(mesh.vertices_mm, v)
    np.testing.assert_array_equal(mesh.faces, TRIS)
    assert mesh.point_data.keys() == pd.keys() and mesh.cell_data.keys() == cd.keys()
    for got, want in [(mesh.point_data, pd), (mesh.cell_data, cd)]:
        for key in want:
            np.testing.assert_array_equal(got[key], want[key])
            assert got[key].dtype.kind == want[key].dtype.kind
    assert mesh.source == str(tmp_path / "s.vtk")


def test_vtk_tetra_round_trip(tmp_path):
    points = np.vstack([CUBE, CUBE.mean(axis=0)])
    tets = np.column_stack([TRIS, np.full(12, 8)])
    write_vtk_tetra(tmp_path / "t.vtk", points, tets, {"u": np.linspace(0, 1, 9)}, {"region": np.arange(12) % 3})
    cells = read_vtk_cells(tmp_path / "t.vtk")
    np.testing.assert_array_equal(cells.points_mm, points)
    np.testing.assert_array_equal(cells.connectivity.reshape(-1, 4), tets)
    assert (cells.cell_types == 10).all()
    np.testing.assert_array_equal(cells.point_data["u"], np.linspace(0, 1, 9))
    np.testing.assert_array_equal(cells.cell_data["region"], np.arange(12) % 3)
    with pytest.raises(MeshFileError, match=r"t\.vtk: holds no surface cells \(VTK cell types \[10\]\)"):
        read_mesh(tmp_path / "t.vtk")


def test_vtk_tetra_reads_in_meshio(tmp_path):
    meshio = pytest.importorskip("meshio", reason="meshio (an independent reader) is not installed")
    write_vtk_tetra(tmp_path / "t.vtk", CUBE, [[0, 1, 3, 4], [1, 2, 3, 6]], cell_data={"region": [1, 2]})
    m = meshio.read(tmp_path / "t.vtk")
    np.testing.assert_array_equal(m.points, CUBE)
    np.testing.assert_array_equal(m.cells_dict["tetra"], [[0, 1, 3, 4], [1, 2, 3, 6]])
    np.testing.assert_array_equal(m.cell_data["region"][0].ravel(), [1, 2])


def vtk_binary_4x() -> bytes:
    """Big-endian 4.x BINARY POLYDATA: a vertex cell, 5 quads, the sixth face as a triangle strip, METADATA,
    point SCALARS and a CELL_DATA FIELD with one value per cell (vertex cell included)."""
    be = lambda a, t: np.asarray(a, dtype=">" + t).tobytes()  # noqa: E731
    strip = QUADS[5][[0, 1, 3, 2]]
    polys = np.column_stack([np.full(5, 4), QUADS[:5]])
    return (b"# vtk DataFile Version 4.2\nhand made\nBINARY\nDATASET POLYDATA\nPOINTS 8 float\n" + be(CUBE, "f4")
            + b"\nMETADATA\nINFORMATION 0\n\n"
            + b"VERTICES 1 2\n" + be([1, 0], "i4")
            + b"\nPOLYGONS 5 25\n" + be(polys, "i4")
            + b"\nTRIANGLE_STRIPS 1 5\n" + be([4, *strip], "i4")
            + b"\nPOINT_DATA 8\nSCALARS weight double 1\nLOOKUP_TABLE default\n" + be(np.arange(8) / 8, "f8")
            + b"\nCELL_DATA 7\nFIELD FieldData 1\nface%20id 1 7 int\n" + be([99, 0, 1, 2, 3, 4, 5], "i4") + b"\n")


def test_vtk_binary_4x_layout_quads_strips_and_data(tmp_path):
    (tmp_path / "b.vtk").write_bytes(vtk_binary_4x())
    mesh = read_mesh(tmp_path / "b.vtk")
    a, b, c, d = QUADS[5]
    assert_cube(mesh, np.vstack([TRIS[:10], [[a, b, d], [d, b, c]]]))  # the strip's diagonal is b-d
    np.testing.assert_array_equal(mesh.point_data["weight"], np.arange(8) / 8)
    np.testing.assert_array_equal(mesh.cell_data["face id"], np.repeat(np.arange(6), 2))  # vertex cell dropped


def test_vtk_truncated_binary(tmp_path):
    data = vtk_binary_4x()
    cut = data.index(b"POLYGONS 5 25\n") + 14 + 40
    (tmp_path / "cut.vtk").write_bytes(data[:cut])
    with pytest.raises(MeshFileError, match=rf"cut\.vtk: byte \d+: binary POLYGONS block ends at byte {cut}, 100 "
                                            r"bytes expected from byte \d+: the file is truncated; re-export it"):
        read_mesh(tmp_path / "cut.vtk")


def test_vtk_ascii_4x_and_5x_layouts(tmp_path):
    points = "\n".join(" ".join(map(str, p)) for p in CUBE)
    polys = "\n".join(f"4 {' '.join(map(str, q))}" for q in QUADS)
    old = (f"# vtk DataFile Version 3.0\n\nASCII\nDATASET POLYDATA\nPOINTS 8 double\n{points}\n"
           f"LINES 1 3\n2 0 1\nPOLYGONS 6 30\n{polys}\nCELL_DATA 7\nSCALARS id int\n0 1 2 3 4 5 6\n")
    (tmp_path / "old.VTK").write_text(old)
    mesh = read_mesh(tmp_path / "old.VTK")
    assert_cube(mesh)
    np.testing.assert_array_equal(mesh.cell_data["id"], np.repeat(np.arange(1, 7), 2))
    offsets = " ".join(str(4 * i) for i in range(7))
    conn = " ".join(map(str, QUADS.ravel()))
    new = (f"# vtk DataFile Version 5.1\nvtk output\nASCII\nDATASET POLYDATA\nPOINTS 8 float\n{points}\n"
           f"METADATA\nINFORMATION 1\nNAME L2_NORM_RANGE LOCATION vtkDataArray\nDATA 2 0 1\n\n"
           f"POLYGONS 7 24\nOFFSETS vtktypeint64\n{offsets}\nCONNECTIVITY vtktypeint64\n{conn}\n")
    (tmp_path / "new.vtk").write_text(new)
    assert_cube(read_mesh(tmp_path / "new.vtk"))
    grid = (f"# vtk DataFile Version 5.1\nvtk output\nASCII\nDATASET UNSTRUCTURED_GRID\nPOINTS 8 float\n{points}\n"
            f"CELLS 14 37\nOFFSETS vtktypeint64\n{' '.join(str(3 * i) for i in range(13))} 37\n"
            f"CONNECTIVITY vtktypeint64\n{' '.join(map(str, TRIS.ravel()))} 0\nCELL_TYPES 13\n{'5 ' * 12}1\n")
    (tmp_path / "grid.vtk").write_text(grid)
    assert_cube(read_mesh(tmp_path / "grid.vtk"))


def test_vtk_truncated_ascii_names_the_line(tmp_path):
    write_vtk_polydata(tmp_path / "s.vtk", CUBE, TRIS)
    lines = (tmp_path / "s.vtk").read_text().splitlines()
    (tmp_path / "s.vtk").write_text("\n".join(lines[:10]) + "\n")
    with pytest.raises(MeshFileError, match=r"s\.vtk: line 5: ASCII POINTS block has 15 of 24 values .*truncated"):
        read_mesh(tmp_path / "s.vtk")


# --- shared TomTec data ------------------------------------------------------------------------------------

def test_shared_vtk_pair_and_ucd_zip_agree(shared_data):
    folder = shared_data / "tomtec_synthetic"
    seq = read_tomtec_zip(folder / "synthetic.UCD.data.zip")
    assert seq.frames_mm.shape == (2, 938, 3) and seq.frames_mm.dtype == np.float64
    assert seq.frame_names == ("synthetic_00.ucd", "synthetic_01.ucd")
    np.testing.assert_array_equal(seq.times_ms, [0.0, 350.0])
    assert (seq.ed_index, seq.es_index, seq.rr_duration_ms) == (0, 1, 1000.0)
    assert seq.header["Number of frames"] == "2"
    for frame, (name, ml) in enumerate([("synthetic_ed.vtk", 23.82), ("synthetic_es.vtk", 51.07)]):
        mesh = read_mesh(folder / name)
        assert mesh.vertices_mm.shape == (938, 3) and mesh.faces.shape == (1872, 3)
        np.testing.assert_array_equal(mesh.faces, seq.faces)
        np.testing.assert_allclose(mesh.vertices_mm, seq.frames_mm[frame], rtol=0, atol=1e-5)
        assert round(enclosed_volume_ml(mesh.vertices_mm, mesh.faces), 2) == ml
        assert round(enclosed_volume_ml(seq.frames_mm[frame], seq.faces), 2) == ml


def test_shared_vtk_truncated(shared_data, tmp_path):
    data = (shared_data / "tomtec_synthetic" / "synthetic_ed.vtk").read_bytes()
    (tmp_path / "synthetic_ed.vtk").write_bytes(data[:1234])
    with pytest.raises(MeshFileError, match=r"synthetic_ed\.vtk: byte \d+: binary POINTS block ends at byte 1234, "
                                            r"11256 bytes expected .*truncated; re-export it"):
        read_mesh(tmp_path / "synthetic_ed.vtk")


# --- UCD and TomTec zips -----------------------------------------------------------------------------------

def ucd_text(ids, order, data=True, values=None, faces=TRIS):
    """A TomTec-style UCD of the cube: node i has id ids[i]; node lines in the given order; tabs and CRLF."""
    values = np.arange(8) * 0.25 if values is None else values
    rows = ["# a comment", f"8 {len(faces)} {2 if data else 0} 0 0"]
    rows += [f"{ids[r]}\t{CUBE[r, 0]}\t{CUBE[r, 1]}\t{CUBE[r, 2]}" for r in order]
    rows += [f"{k + 7} 1 tri {ids[a]} {ids[b]} {ids[c]}" for k, (a, b, c) in enumerate(faces)]
    if data:
        rows += ["2 1 1", "wall_motion, mm", "region, none"] + [f"{ids[r]} {values[r]} {r % 3}" for r in order[::-1]]
    return "\r\n".join(rows) + "\r\n"


def test_ucd_ids_from_one_shuffled(tmp_path):
    ids = np.random.default_rng(2).permutation(8) + 1
    order = np.random.default_rng(3).permutation(8)
    (tmp_path / "c.ucd").write_bytes(ucd_text(ids, order).encode())
    mesh = read_mesh(tmp_path / "c.ucd")
    np.testing.assert_array_equal(mesh.vertices_mm, CUBE[order])  # vertices in file order
    assert_cube(mesh)
    np.testing.assert_array_equal(mesh.point_data["wall_motion"], np.arange(8)[order] * 0.25)
    np.testing.assert_array_equal(mesh.point_data["region"], order % 3)


def test_ucd_truncated_and_unknown_id(tmp_path):
    text = ucd_text(np.arange(8), np.arange(8)).replace("\r\n", "\n").splitlines()
    (tmp_path / "cut.ucd").write_text("\n".join(text[:15]) + "\n")
    with pytest.raises(MeshFileError, match=r"cut\.ucd: line 15: the file ends after 5 of 12 cell lines .*truncated"):
        read_mesh(tmp_path / "cut.ucd")
    (tmp_path / "bad.ucd").write_text("\n".join(text).replace("tri 0 3 2", "tri 0 3 42") + "\n")
    with pytest.raises(MeshFileError, match=r"bad\.ucd: line 11: the cell references node id 42"):
        read_mesh(tmp_path / "bad.ucd")


def tomtec_zip(path, frames, header="# General\nNumber of frames\t3\nAverage RR Duration\t900\n"
                                    "Enddiastole time\t0\nEndsystole time\t290\nHeart rate\t66\n"
                                    "# Timestamps\n0\n300\n600\n"):
    with zipfile.ZipFile(path, "w") as z:
        z.writestr("p_header.txt", header)
        for name, text in frames.items():
            z.writestr(name, text)
    return path


def test_tomtec_zip_sorts_frames_and_aligns_node_order(tmp_path):
    ids = np.arange(100, 108)
    frames = {"p_10.ucd": ucd_text(ids, np.arange(8)[::-1], data=False),  # same nodes listed in another order
              "p_2.ucd": ucd_text(ids, np.arange(8)), "p_0.ucd": ucd_text(ids, np.arange(8))}
    seq = read_tomtec_zip(tomtec_zip(tmp_path / "p.UCD.data.zip", frames))
    assert seq.frame_names == ("p_0.ucd", "p_2.ucd", "p_10.ucd")
    for frame in seq.frames_mm:
        np.testing.assert_array_equal(frame, CUBE)
    np.testing.assert_array_equal(seq.faces, TRIS)
    assert (seq.ed_index, seq.es_index, seq.rr_duration_ms) == (0, 1, 900.0)
    assert seq.header["Heart rate"] == "66"


def test_tomtec_zip_frame_with_other_topology(tmp_path):
    ids = np.arange(8)
    frames = {"p_00.ucd": ucd_text(ids, ids), "p_01.ucd": ucd_text(ids, ids),
              "p_02.ucd": ucd_text(ids, ids, faces=TRIS[::-1])}
    with pytest.raises(MeshFileError, match=r"p\.UCD\.data\.zip/p_02\.ucd: has other triangles than p_00\.ucd"):
        read_tomtec_zip(tomtec_zip(tmp_path / "p.UCD.data.zip", frames))
    header = "# General\nEndsystole time\t290\n# Timestamps\n0\n"
    frames = {"p_00.ucd": ucd_text(ids, ids), "p_01.ucd": ucd_text(ids, ids)}
    with pytest.raises(MeshFileError, match="lists 1 timestamps for 2 frames"):
        read_tomtec_zip(tomtec_zip(tmp_path / "q.UCD.data.zip", frames, header))


# --- OBJ, PLY, STL -----------------------------------------------------------------------------------------

def test_obj_round_trip_and_hand_fixture(tmp_path):
    write_obj(tmp_path / "c.obj", CUBE, TRIS)
    mesh = read_mesh(tmp_path / "c.obj")
    np.testing.assert_array_equal(mesh.vertices_mm, CUBE)
    np.testing.assert_array_equal(mesh.faces, TRIS)
    forms = ["{}", "{}/1", "{}//1", "{}/1/1"]
    lines = ["# cube", "mtllib c.mtl", "o cube"] + [f"v {x} {y} {z}" for x, y, z in CUBE] + ["vt 0 0", "vn 0 0 1"]
    lines += ["g side", "usemtl m", "s off", "l 1 2"]
    for k, q in enumerate(QUADS):  # quads, alternately with 1-based and negative indices, in every v/vt/vn form
        idx = q + 1 if k % 2 else q - 8
        lines.append("f " + " ".join(forms[k % 4].format(i) for i in idx))
    (tmp_path / "hand.OBJ").write_text("\n".join(lines) + "\n")
    assert_cube(read_mesh(tmp_path / "hand.OBJ"))
    (tmp_path / "bad.obj").write_text("v 0 0 0\nv 1 0 0\nv 0 1 0\nf 1 2 4\n")
    with pytest.raises(MeshFileError, match=r"bad\.obj: line 4: face references a vertex outside 1\.\.3"):
        read_mesh(tmp_path / "bad.obj")


@pytest.mark.parametrize("binary", [True, False])
def test_ply_round_trip(tmp_path, binary):
    v = np.random.default_rng(1).normal(size=(8, 3)) * 25
    write_ply(tmp_path / "c.ply", v, TRIS, binary=binary)
    mesh = read_mesh(tmp_path / "c.ply")
    np.testing.assert_array_equal(mesh.vertices_mm, v)
    np.testing.assert_array_equal(mesh.faces, TRIS)


def ply_fixture(fmt: str) -> bytes:
    """Cube with float x,y,z plus uchar/float vertex properties, faces mixing quads and triangles (ushort
    counts, uint indices) with an int flag, and a trailing 'edge' element."""
    faces = [list(q) for q in QUADS[:3]] + TRIS[6:].tolist()
    head = (f"ply\nformat {fmt} 1.0\ncomment hand made\nobj_info none\nelement vertex 8\nproperty float x\n"
            "property float y\nproperty float z\nproperty uchar red\nproperty float quality\n"
            f"element face {len(faces)}\nproperty list ushort uint vertex_indices\nproperty int flag\n"
            "element edge 1\nproperty int vertex1\nproperty int vertex2\nend_header\n").encode()
    if fmt == "ascii":
        body = "".join(f"{x} {y} {z} {10 * i} {i / 2}\n" for i, (x, y, z) in enumerate(CUBE.astype(np.float32)))
        body += "".join(f"{len(f)} {' '.join(map(str, f))} {k}\n" for k, f in enumerate(faces)) + "0 1\n"
        return head + body.encode()
    e = "<" if fmt == "binary_little_endian" else ">"
    body = b"".join(struct.pack(e + "fffBf", *p, 10 * i, i / 2) for i, p in enumerate(CUBE))
    body += b"".join(struct.pack(f"{e}H{len(f)}Ii", len(f), *f, k) for k, f in enumerate(faces))
    return head + body + struct.pack(e + "ii", 0, 1)


@pytest.mark.parametrize("fmt", ["ascii", "binary_little_endian", "binary_big_endian"])
def test_ply_hand_fixtures(tmp_path, fmt):
    (tmp_path / "c.PLY").write_bytes(ply_fixture(fmt))
    mesh = read_mesh(tmp_path / "c.PLY")
    np.testing.assert_allclose(mesh.vertices_mm, CUBE, rtol=1e-7)
    assert rolled(CUBE, mesh.faces) == rolled(CUBE, TRIS)
    np.testing.assert_array_equal(mesh.point_data["red"], np.arange(8) * 10)
    np.testing.assert_array_equal(mesh.point_data["quality"], np.arange(8) / 2)
    np.testing.assert_array_equal(mesh.cell_data["flag"], [0, 0, 1, 1, 2, 2, 3, 4, 5, 6, 7, 8])


def test_ply_truncated_binary(tmp_path):
    (tmp_path / "cut.ply").write_bytes(ply_fixture("binary_big_endian")[:-40])
    with pytest.raises(MeshFileError, match=r"cut\.ply: binary face element ends at byte \d+ in row 8 of 9.*truncated"):
        read_mesh(tmp_path / "cut.ply")


def stl_binary(header: bytes) -> bytes:
    rows = b"".join(struct.pack("<3f", 0, 0, 0) + CUBE[t].astype("<f4").tobytes() + b"\0\0" for t in TRIS)
    return header.ljust(80, b" ") + struct.pack("<I", len(TRIS)) + rows


@pytest.mark.parametrize("kind", ["ascii", "binary", "binary starting with solid"])
def test_stl_merges_identical_corners(tmp_path, kind):
    if kind == "ascii":
        facets = "".join("facet normal 0 0 0\n outer loop\n" + "".join(f"  vertex {x} {y} {z}\n" for x, y, z in CUBE[t])
                         + " endloop\nendfacet\n" for t in TRIS)
        data = f"solid cube\n{facets}endsolid cube\n".encode()
    else:
        data = stl_binary(b"solid cube, exported by a CAD tool" if "solid" in kind else b"binary cube")
    (tmp_path / "c.stl").write_bytes(data)
    mesh = read_mesh(tmp_path / "c.stl")
    assert mesh.vertices_mm.shape == (8, 3) and mesh.faces.shape == (12, 3)
    np.testing.assert_allclose(mesh.vertices_mm, CUBE[[0, 3, 2, 1, 4, 5, 6, 7]], rtol=1e-7)  # first-occurrence order
    assert enclosed_volume_ml(mesh.vertices_mm, mesh.faces) == pytest.approx(1.0, rel=1e-6)


def test_stl_truncated(tmp_path):
    (tmp_path / "cut.stl").write_bytes(stl_binary(b"solid cube")[:-30])
    with pytest.raises(MeshFileError, match=r"cut\.stl: binary STL announces 12 triangles \(684 bytes\) but the file "
                                            r"ends at byte 654.*truncated"):
        read_mesh(tmp_path / "cut.stl")
    (tmp_path / "cut2.stl").write_text("solid x\nfacet normal 0 0 1\n outer loop\n  vertex 0 0 0\n")
    with pytest.raises(MeshFileError, match=r"cut2\.stl: ASCII STL ends at line 5 without 'endsolid'"):
        read_mesh(tmp_path / "cut2.stl")


# --- dispatch and writers ----------------------------------------------------------------------------------

def test_unknown_extension_lists_supported(tmp_path):
    with pytest.raises(MeshFileError, match=r"s\.off: extension '\.off' is not supported; use one of \.vtk, \.obj, "
                                            r"\.ply, \.stl, \.ucd"):
        read_mesh(tmp_path / "s.off")
    with pytest.raises(MeshFileError, match="read_tomtec_zip"):
        read_mesh(tmp_path / "s.UCD.data.zip")


@pytest.mark.parametrize("write", [write_obj, write_ply, write_vtk_polydata])
def test_writers_need_the_folder_and_touch_only_the_path(tmp_path, write):
    with pytest.raises(FileNotFoundError, match="does not exist; create it first"):
        write(tmp_path / "missing" / "s.out", CUBE, TRIS)
    assert list(tmp_path.iterdir()) == []
    (tmp_path / "s.out").write_text("old")
    write(tmp_path / "s.out", CUBE, TRIS)
    write(tmp_path / "s.out", CUBE, TRIS)
    assert [p.name for p in tmp_path.iterdir()] == ["s.out"] and (tmp_path / "s.out").read_bytes() != b"old"
    with pytest.raises(ValueError, match="reference vertices outside 0..7"):
        write(tmp_path / "s.out", CUBE, TRIS + 1)

"""Mesh readers and writers: round trips, hand-written fixtures of each format flavour, the shared TomTec data,
and the error messages for truncated or malformed files."""
import re
import struct
import time
import zipfile

import numpy as np
import pytest

from rv_parcellation.core.io import (
    MeshFileError,
    read_mesh,
    read_tomtec_zip,
    write_obj,
    write_ply,
    write_stl,
    write_ucd,
    write_vtk_polydata,
    write_vtk_tetra,
    written_suffix,
)
from rv_parcellation.core.io.vtk import read_vtk_cells
from rv_parcellation.core.mesh.volume import enclosed_volume_ml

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

@pytest.mark.parametrize("binary", [False, True])
def test_vtk_polydata_round_trip(tmp_path, binary):
    rng = np.random.default_rng(0)
    v = rng.normal(size=(8, 3)) * 30
    pd = {"distance mm": rng.random(8), "label": np.arange(8) % 3, "frame": rng.random((8, 3)),
          "large": np.arange(8) * 2**40}
    cd = {"region": np.arange(12) % 4, "area": rng.random(12)}
    write_vtk_polydata(tmp_path / "s.vtk", v, TRIS, pd, cd, binary=binary)
    assert (tmp_path / "s.vtk").read_bytes().split(b"\n")[2] == (b"BINARY" if binary else b"ASCII")
    mesh = read_mesh(tmp_path / "s.vtk")
    np.testing.assert_array_equal(mesh.vertices_mm, v)
    np.testing.assert_array_equal(mesh.faces, TRIS)
    assert mesh.point_data.keys() == pd.keys() and mesh.cell_data.keys() == cd.keys()
    for got, want in [(mesh.point_data, pd), (mesh.cell_data, cd)]:
        for key in want:
            np.testing.assert_array_equal(got[key], want[key])
            assert got[key].dtype.kind == want[key].dtype.kind
    assert mesh.source == str(tmp_path / "s.vtk")


@pytest.mark.parametrize("binary", [False, True])
def test_vtk_tetra_round_trip(tmp_path, binary):
    points = np.vstack([CUBE, CUBE.mean(axis=0)])
    tets = np.column_stack([TRIS, np.full(12, 8)])
    write_vtk_tetra(tmp_path / "t.vtk", points, tets, {"u": np.linspace(0, 1, 9)}, {"region": np.arange(12) % 3},
                    binary=binary)
    cells = read_vtk_cells(tmp_path / "t.vtk")
    np.testing.assert_array_equal(cells.points_mm, points)
    np.testing.assert_array_equal(cells.connectivity.reshape(-1, 4), tets)
    assert (cells.cell_types == 10).all()
    np.testing.assert_array_equal(cells.point_data["u"], np.linspace(0, 1, 9))
    np.testing.assert_array_equal(cells.cell_data["region"], np.arange(12) % 3)
    with pytest.raises(MeshFileError, match=r"t\.vtk: holds no surface cells \(VTK cell types \[10\]\)"):
        read_mesh(tmp_path / "t.vtk")


@pytest.mark.parametrize("binary", [False, True])
def test_vtk_tetra_reads_in_meshio(tmp_path, binary):
    meshio = pytest.importorskip("meshio", reason="meshio (an independent reader) is not installed")
    write_vtk_tetra(tmp_path / "t.vtk", CUBE, [[0, 1, 3, 4], [1, 2, 3, 6]], cell_data={"region": [1, 2]},
                    binary=binary)
    m = meshio.read(tmp_path / "t.vtk")
    np.testing.assert_array_equal(m.points, CUBE)
    np.testing.assert_array_equal(m.cells_dict["tetra"], [[0, 1, 3, 4], [1, 2, 3, 6]])
    np.testing.assert_array_equal(m.cell_data["region"][0].ravel(), [1, 2])


def test_vtk_binary_tetra_has_the_legacy_layout(tmp_path):
    """Read back by hand, not by our reader: big-endian doubles, int32 cells and types, block by block."""
    points = np.vstack([CUBE, CUBE.mean(axis=0)])
    tets = np.column_stack([TRIS, np.full(12, 8)])
    write_vtk_tetra(tmp_path / "t.vtk", points, tets, cell_data={"region": np.arange(12) % 3}, binary=True)
    data = (tmp_path / "t.vtk").read_bytes()
    head = b"# vtk DataFile Version 4.2\nrv_parcellation\nBINARY\nDATASET UNSTRUCTURED_GRID\nPOINTS 9 double\n"
    assert data.startswith(head)
    at = len(head)
    np.testing.assert_array_equal(np.frombuffer(data, ">f8", 27, at).reshape(9, 3), points)
    at += 27 * 8
    cells_head = b"\nCELLS 12 60\n"
    assert data[at:at + len(cells_head)] == cells_head
    at += len(cells_head)
    cells = np.frombuffer(data, ">i4", 60, at).reshape(12, 5)
    np.testing.assert_array_equal(cells, np.column_stack([np.full(12, 4), tets]))
    at += 60 * 4
    types_head = b"\nCELL_TYPES 12\n"
    assert data[at:at + len(types_head)] == types_head
    np.testing.assert_array_equal(np.frombuffer(data, ">i4", 12, at + len(types_head)), np.full(12, 10))
    tail = b"\nCELL_DATA 12\nSCALARS region int 1\nLOOKUP_TABLE default\n"
    at += len(types_head) + 48
    assert data[at:at + len(tail)] == tail
    np.testing.assert_array_equal(np.frombuffer(data, ">i4", 12, at + len(tail)), np.arange(12) % 3)
    assert data.endswith(b"\n") and len(data) == at + len(tail) + 48 + 1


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


def test_stl_written_back_keeps_the_numbering_it_was_read_with(tmp_path):
    (tmp_path / "c.stl").write_bytes(stl_binary(b"binary cube"))
    mesh = read_mesh(tmp_path / "c.stl")
    moved = mesh.vertices_mm * 1.5 - 2.0
    write_stl(tmp_path / "moved.stl", moved, mesh.faces)
    again = read_mesh(tmp_path / "moved.stl")
    np.testing.assert_array_equal(again.faces, mesh.faces)
    np.testing.assert_allclose(again.vertices_mm, moved, rtol=1e-7)  # float32
    assert (tmp_path / "moved.stl").stat().st_size == 84 + 50 * 12
    normals = np.frombuffer((tmp_path / "moved.stl").read_bytes()[84:], dtype=[("n", "<f4", (3,)), ("c", "<f4", (9,)),
                                                                            ("a", "<u2")])["n"]
    corners = moved[mesh.faces]
    expected = np.cross(corners[:, 1] - corners[:, 0], corners[:, 2] - corners[:, 0])
    np.testing.assert_allclose(normals, expected / np.linalg.norm(expected, axis=1, keepdims=True), atol=1e-6)


def test_ucd_round_trip_and_tomtec_layout(tmp_path):
    v = CUBE + np.array([1e-9, -3.25, 1 / 3])
    write_ucd(tmp_path / "c.ucd", v, TRIS)
    lines = (tmp_path / "c.ucd").read_text().splitlines()
    assert lines[0] == "8 12 0 0 0" and lines[1].startswith("0 ") and lines[9].startswith("0 1 tri ")
    mesh = read_mesh(tmp_path / "c.ucd")
    np.testing.assert_array_equal(mesh.vertices_mm, v)
    np.testing.assert_array_equal(mesh.faces, TRIS)


def test_the_written_format_is_the_inputs():
    assert [written_suffix(f"s{ext}") for ext in (".vtk", ".OBJ", ".ply", ".stl", ".ucd")] == [
        ".vtk", ".obj", ".ply", ".stl", ".ucd"]
    assert written_suffix("p01.UCD.data.zip") == ".ucd"  # a TomTec export's frames are UCD
    assert written_suffix("s.off") == ".vtk"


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


@pytest.mark.parametrize("write", [write_obj, write_ply, write_stl, write_ucd, write_vtk_polydata])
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


# --- malformed files: one clean MeshFileError each ----------------------------------------------------------

BIG = str(2**64)  # beyond int64


def refused(path, data, pattern, reader=read_mesh):
    """Write data to path, read it, and check that the one-line MeshFileError matches pattern."""
    path.write_bytes(data if isinstance(data, bytes) else data.encode("latin-1"))
    with pytest.raises(MeshFileError, match=pattern) as info:
        reader(path)
    assert "\n" not in str(info.value) and len(str(info.value)) < 1000
    return str(info.value)


def vtk_ascii(body: str, version="4.2") -> str:
    return f"# vtk DataFile Version {version}\nx\nASCII\nDATASET POLYDATA\n{body}"


def vtk_binary(body: bytes) -> bytes:
    return b"# vtk DataFile Version 4.2\nx\nBINARY\nDATASET POLYDATA\n" + body


VTK_POINTS = "POINTS 8 double\n" + "\n".join(" ".join(map(str, p)) for p in CUBE) + "\n"
VTK_POLYS = "POLYGONS 6 30\n" + "\n".join(f"4 {' '.join(map(str, q))}" for q in QUADS) + "\n"


@pytest.mark.parametrize("body, pattern", [
    (f"POINTS {BIG} float\n0 0 0\n", rf"line 5: POINTS count '{BIG}' is more than the file can hold \(\d+ at most\)"),
    ("POINTS -3 float\n", r"line 5: POINTS count '-3' is not a whole number >= 0"),
    (VTK_POINTS + f"POLYGONS 1 {BIG}\n3 0 1 2\n", rf"line 14: POLYGONS size '{BIG}' is more than the file can hold"),
    (VTK_POINTS + "POLYGONS 100000000000 4\n3 0 1 2\n", r"line 14: POLYGONS count '100000000000' is more than the"),
    (VTK_POINTS + f"POLYGONS 1 4\n3 0 1 {BIG}\n", rf"line 15: POLYGONS value '{BIG}' is not an integer \(64-bit\)"),
    (VTK_POINTS + "POLYGONS 2 8\n-1 0 1 2\n3 0 1 2\n", r"line 14: POLYGONS cell 1 has -1 points"),
    (VTK_POINTS + "POLYGONS 1 4\n3 0 1.5 2\n", r"line 15: POLYGONS value '1.5' is not an integer"),
    (VTK_POINTS.replace("0.1 0.1 0.1", "0.1 nan 0.1") + VTK_POLYS, r"line 6: POINTS value nan is not a finite number"),
    (VTK_POINTS.replace("0.1 0.1 0.1", "0.1 1e999 0.1") + VTK_POLYS, r"line 6: POINTS value inf is not a finite"),
    (VTK_POINTS.replace("10.1 0.1 0.1", "10.1 x 0.1") + VTK_POLYS, r"line 7: POINTS value 'x' is not a number"),
    (VTK_POINTS + VTK_POLYS + "POINT_DATA 8\nSCALARS s float 0\n",
     r"line 22: SCALARS component count '0' is not a whole number >= 1"),
    (VTK_POINTS + VTK_POLYS + "POINT_DATA 8\nSCALARS s float -2\n", r"line 22: SCALARS component count '-2' is not a"),
    (VTK_POINTS + VTK_POLYS + f"POINT_DATA 8\nLOOKUP_TABLE t {BIG}\n", r"line 22: LOOKUP_TABLE size '\d+' is more"),
    (VTK_POINTS + VTK_POLYS + "POINT_DATA 8\nLOOKUP_TABLE t 100\n0 0 0 1\n",
     r"line 22: ASCII LOOKUP_TABLE 't' block needs 400 values but only 8 bytes follow: the file is truncated"),
    (VTK_POINTS + VTK_POLYS + "POINT_DATA 8\nCOLOR_SCALARS c 100000000\n",
     r"line 22: COLOR_SCALARS component count '100000000' is more than the file"),
    (VTK_POINTS + VTK_POLYS + "CELL_DATA 6\nFIELD f 1\na 10 6 int\n1 2\n",
     r"line 23: ASCII FIELD array 'a' block needs 60 values but only 4 bytes follow: the file is truncated"),
    (VTK_POINTS + VTK_POLYS + "CELL_DATA 6\nFIELD f 1\na 2 6 int\n" + "10 " * 11,
     r"line 23: ASCII FIELD array 'a' block has 11 of 12 values when the file ends at line 24: the file is truncated"),
    (VTK_POINTS + VTK_POLYS + "CELL_DATA 6\nFIELD f 1\na 0 6 int\n", r"line 23: FIELD array 'a' component count '0'"),
    (VTK_POINTS + VTK_POLYS + "CELL_DATA 6\nFIELD f 1e9\n", r"line 22: FIELD array count '1e9' is not a whole number"),
    (VTK_POINTS + "POLYGONS 7 24\nOFFSETS float\n0 4 8 12 16 20 24\nCONNECTIVITY int\n" + "0 1 2 3 " * 6 + "\n",
     r"line 15: POLYGONS OFFSETS has data type 'float'; cells need an integer type"),
])
def test_vtk_ascii_malformed(tmp_path, body, pattern):
    refused(tmp_path / "m.vtk", vtk_ascii(body), r"m\.vtk: " + pattern)


def test_vtk_binary_counts_beyond_the_file(tmp_path):
    points = b"POINTS 8 float\n" + CUBE.astype(">f4").tobytes() + b"\n"
    n = 2**63 // 12 + 1  # 3 n * 4 bytes overflows int64
    refused(tmp_path / "a.vtk", vtk_binary(f"POINTS {n} float\n".encode() + b"\0" * 96),
            rf"a\.vtk: byte \d+: POINTS count '{n}' is more than the file can hold")
    refused(tmp_path / "b.vtk", vtk_binary(points + b"POLYGONS 5 4\nOFFSETS vtktypeint64\n" + b"\0" * 16),
            r"b\.vtk: byte \d+: binary POLYGONS OFFSETS block ends at byte \d+, 40 bytes expected")
    refused(tmp_path / "c.vtk", vtk_binary(points + b"POLYGONS 2 8\n" + np.array([-5, 0, 1, 2] * 2, ">i4").tobytes()),
            r"c\.vtk: byte \d+: POLYGONS cell 1 has -5 points")
    big = np.array([3, 0, 1, 2**63 - 1], ">u8").tobytes()
    refused(tmp_path / "d.vtk", vtk_binary(points + b"POLYGONS 2 3\nOFFSETS int\n" + np.array([0, 3], ">i4").tobytes()
                                           + b"\nCONNECTIVITY vtktypeuint64\n" + big[8:]),
            r"d\.vtk: a face references vertex 9223372036854775807 but the file has 8 vertices")
    nan = CUBE.astype(">f4")
    nan[2, 1] = np.nan
    refused(tmp_path / "e.vtk", vtk_binary(b"POINTS 8 float\n" + nan.tobytes() + b"\n"),
            r"e\.vtk: byte 96: POINTS value nan is not a finite number")


def test_vtk_long_lines_are_quoted_short(tmp_path):
    message = refused(tmp_path / "l.vtk", vtk_ascii("X" * 2_000_000 + "\n"), r"l\.vtk: line 5: unknown section 'X")
    assert "(2,000,000 characters)" in message and len(message) < 300
    data = vtk_ascii("").replace("ASCII", "A" * 100_000)
    message = refused(tmp_path / "m.vtk", data, r"m\.vtk: line 3 is 'AAAA.*\(100,000 characters\), expected ASCII")
    assert len(message) < 300


def test_vtk_many_small_sections_read_in_linear_time(tmp_path):
    """Each ASCII block splits only a window of the file, not all that follows it (was quadratic)."""
    arrays = "".join(f"SCALARS s{k} float 1\n0.5\n" for k in range(50_000))
    write_vtk_polydata(tmp_path / "c.vtk", CUBE, TRIS)
    data = (tmp_path / "c.vtk").read_text() + "POINT_DATA 1\n" + arrays
    (tmp_path / "many.vtk").write_text(data)
    start = time.perf_counter()
    cells = read_vtk_cells(tmp_path / "many.vtk")
    assert len(cells.point_data) == 50_000 and time.perf_counter() - start < 5


@pytest.mark.parametrize("lines, pattern", [
    (f"f 1 2 {BIG}", r"line 4: face references a vertex outside 1\.\.3"),
    (f"f 1 2 -{BIG}", r"line 4: face references a vertex outside 1\.\.3"),
    ("f 1 2 1e3", r"line 4: malformed 'f' record 'f 1 2 1e3'"),
    ("v 1 2 \x003", r"line 4: malformed 'v' record 'v 1 2 \\x003'"),
    ("f 1 2 3\nv nan 0 0", r"line 5: vertex 4 has a coordinate that is not a finite number \(nan, 0, 0\)"),
    ("f 1 2 3\nv 1e999 0 0", r"line 5: vertex 4 has a coordinate that is not a finite number \(inf, 0, 0\)"),
    ("f " + "1 " * 100_000 + "x", r"line 4: malformed 'f' record 'f 1 1 .*\(200,003 characters\); fix or re-export"),
])
def test_obj_malformed(tmp_path, lines, pattern):
    message = refused(tmp_path / "m.obj", "v 0 0 0\nv 1 0 0\nv 0 1 0\n" + lines + "\n", r"m\.obj: " + pattern)
    assert len(message) < 300


def test_obj_one_face_of_a_million_indices_is_linear(tmp_path):
    (tmp_path / "big.obj").write_text("v 0 0 0\nv 1 0 0\nv 0 1 0\nf " + "1 2 3 " * 333_334 + "\n")
    start = time.perf_counter()
    assert read_mesh(tmp_path / "big.obj").faces.shape == (1_000_000, 3)
    assert time.perf_counter() - start < 10


def ply_text(header: str, body: str, fmt="ascii") -> bytes:
    return (f"ply\nformat {fmt} 1.0\n{header}end_header\n").encode() + body.encode()


PLY_HEAD = ("element vertex 3\nproperty float x\nproperty float y\nproperty float z\n"
            "element face 1\nproperty list uchar int vertex_indices\n")
PLY_BODY = "0 0 0\n1 0 0\n0 1 0\n"


@pytest.mark.parametrize("header, body, pattern", [
    (PLY_HEAD, PLY_BODY + "3 0 1 1e20\n", r"line 13: face element row 1: vertex_indices value 1e\+20 does not fit"),
    (PLY_HEAD, PLY_BODY + "3 0 1 1.5\n", r"line 13: face element row 1: vertex_indices value 1\.5 does not fit"),
    (PLY_HEAD, PLY_BODY + "3 0 1 nan\n", r"line 13: face element row 1: vertex_indices value nan does not"),
    (PLY_HEAD, PLY_BODY + "300 0 1 2\n",
     r"line 13: face element row 1 has a list of length 300, which is not a count of type 'uchar'"),
    (PLY_HEAD, PLY_BODY + "-1 0 1 2\n", r"line 13: face element row 1 has a list of length -1"),
    (PLY_HEAD, "0 0 0\n1 x 0\n0 1 0\n3 0 1 2\n", r"line 11: vertex element row 2: 'x' is not a number"),
    (PLY_HEAD, "0 0 0\n1 1e999 0\n0 1 0\n3 0 1 2\n", r"vertex 2 has a coordinate that is not a finite number"),
    (PLY_HEAD.replace("float x", "uchar x"), "0 0 0\n256 0 0\n0 1 0\n3 0 1 2\n",
     r"line 11: vertex element row 2: x value 256 does not fit its type 'uchar'"),
    (PLY_HEAD.replace("float x", "float x\nproperty float x"), "",
     r"header line 5 'property float x' declares property 'x' of element 'vertex' a second time"),
    (PLY_HEAD + "element vertex 2\n", "", r"header line 9 'element vertex 2' declares element 'vertex' a second"),
    (PLY_HEAD.replace("vertex 3", "vertex -1"), "", r"header line 3 'element vertex -1' has a negative count"),
    (PLY_HEAD.replace("face 1", "face 1e30"), "", r"header line 7 'element face 1e30' is not valid PLY"),
    (PLY_HEAD.replace("list uchar", "list float"), "",
     r"header line 8 .* has a list count of type 'float'; a count must be an integer type"),
    (PLY_HEAD.replace("face 1", f"face {BIG}"), PLY_BODY + "3 0 1 2\n",
     rf"ASCII face element ends at line 14 in row 2 of {BIG}: the file is truncated"),
])
def test_ply_malformed(tmp_path, header, body, pattern):
    refused(tmp_path / "m.ply", ply_text(header, body), r"m\.ply: " + pattern)


def test_ply_binary_counts_beyond_the_file(tmp_path):
    head = PLY_HEAD.replace("list uchar int", "list uint int")
    verts = np.zeros((3, 3), "<f4").tobytes()
    refused(tmp_path / "a.ply", ply_text(head.replace("vertex 3", f"vertex {2**61}"), "", "binary_little_endian")
            + verts, rf"a\.ply: binary vertex element ends at byte \d+ in row 4 of {2**61}: the file is truncated")
    refused(tmp_path / "b.ply", ply_text(head, "", "binary_little_endian") + verts + struct.pack("<I", 2**32 - 1),
            r"b\.ply: binary face element ends at byte \d+ in row 1 of 1: the file is truncated")


def test_ply_mixed_lists_read_in_linear_time(tmp_path):
    """Faces of alternating sizes are laid out row by row with plain integers, then gathered vectorised."""
    n = 100_000
    head = PLY_HEAD.replace("face 1", f"face {2 * n}")
    body = PLY_BODY + "3 0 1 2\n4 0 1 2 0\n" * n
    (tmp_path / "mixed.ply").write_bytes(ply_text(head, body))
    start = time.perf_counter()
    assert read_mesh(tmp_path / "mixed.ply").faces.shape == (3 * n, 3)
    assert time.perf_counter() - start < 10


def stl_ascii_text(corner: str) -> str:
    return ("solid x\nfacet normal 0 0 1\n outer loop\n  vertex 0 0 0\n  vertex " + corner
            + "\n  vertex 0 1 0\n endloop\nendfacet\nendsolid\n")


def test_stl_malformed(tmp_path):
    refused(tmp_path / "a.stl", stl_ascii_text("1 0 1e999"),
            r"a\.stl: line 5: corner 2 of triangle 1 has a coordinate that is not a finite number \(1, 0, inf\)")
    refused(tmp_path / "b.stl", stl_ascii_text("1 0 x"),
            r"b\.stl: line 5: ASCII STL vertex '1 0 x' has a coordinate that is not a number")
    message = refused(tmp_path / "c.stl", stl_ascii_text("1 0 " + "9" * 100_000 + "x"), r"c\.stl: line 5: ASCII STL")
    assert len(message) < 300
    data = bytearray(stl_binary(b"binary"))
    data[84 + 50 * 3 + 12 + 12 + 4:84 + 50 * 3 + 12 + 12 + 8] = struct.pack("<f", np.inf)
    refused(tmp_path / "d.stl", bytes(data), r"d\.stl: byte 258: corner 2 of triangle 4 has a coordinate that is not "
                                             r"a finite number \(\S+, inf, \S+\)")


@pytest.mark.parametrize("edit, pattern", [
    (lambda t: t.replace("8 12 2 0 0", f"{BIG} 12 2 0 0"), rf"line 2: node count '{BIG}' is more than the file can"),
    (lambda t: t.replace("8 12 2 0 0", "8 12 -2 0 0"), r"line 2: node-data count '-2' is not a whole number >= 0"),
    (lambda t: t.replace("8 12 2 0 0", "8 12 99999999 0 0"), r"line 2: node-data count '99999999' is more than"),
    (lambda t: t.replace("8 12 2 0 0", "8 12 3 0 0"), r"line 23: node-data sizes '1 1' do not add up to 3 values"),
    (lambda t: t.replace("\n3\t", f"\n{BIG}\t"), rf"line 6: node id '{BIG}' is not an integer \(64-bit\)"),
    (lambda t: t.replace("tri 0 3 2", f"tri 0 3 {BIG}"), rf"line 11: cell node id '{BIG}' is not an integer"),
    (lambda t: t.replace("0.1\t0.1\t0.1", "0.1\tnan\t0.1", 1),
     r"line 3: vertex 1 has a coordinate that is not a finite number \(0\.1, nan, 0\.1\)"),
    (lambda t: t.replace("10.1\t0.1\t0.1", "10.1\t0.1\t" + "7" * 10_000 + "x", 1),
     r"line 4: node coordinate '7777.*\(10,001 characters\) is not a number"),
    (lambda t: t.replace("2 1 1\n", "\n\n# note\n   \n2 1 1\n").replace("\n7 1.75", "\n77 1.75"),
     r"line 30: node id 77 is not defined"),
])
def test_ucd_malformed(tmp_path, edit, pattern):
    text = edit(ucd_text(np.arange(8), np.arange(8)).replace("\r\n", "\n"))
    message = refused(tmp_path / "m.ucd", text, r"m\.ucd: " + pattern)
    assert len(message) < 300


def test_ucd_blank_line_flood_is_fast(tmp_path):
    """Blank and comment lines anywhere are skipped, at regex speed, and line numbers stay exact."""
    text = ucd_text(np.arange(8), np.arange(8)).replace("\r\n", "\n")
    text = text.replace("2 1 1\n", "\n" * 5_000_000 + "  \n" * 100_000 + "# c\n" * 100_000 + "2 1 1\n")
    (tmp_path / "flood.ucd").write_text(text)
    start = time.perf_counter()
    assert read_mesh(tmp_path / "flood.ucd").faces.shape == (12, 3)
    assert time.perf_counter() - start < 5
    refused(tmp_path / "bad.ucd", text.replace("\n7 1.75", "\n77 1.75"), r"bad\.ucd: line 5200026: node id 77 is not "
                                                                          r"defined")


@pytest.mark.parametrize("data", [b"", b"\n\n  \n", b"\xff\xfe\x00garbage\x00" * 100])
@pytest.mark.parametrize("suffix", [".vtk", ".obj", ".ply", ".stl", ".ucd"])
def test_empty_and_binary_garbage_files(tmp_path, suffix, data):
    refused(tmp_path / f"g{suffix}", data, rf"g{re.escape(suffix)}: ")


def test_a_folder_is_an_os_error(tmp_path):
    for suffix in (".vtk", ".obj", ".ply", ".stl", ".ucd"):
        (tmp_path / f"d{suffix}").mkdir()
        with pytest.raises(OSError):
            read_mesh(tmp_path / f"d{suffix}")
    (tmp_path / "d.UCD.data.zip").mkdir()
    with pytest.raises(OSError):
        read_tomtec_zip(tmp_path / "d.UCD.data.zip")


# --- malformed TomTec zips ------------------------------------------------------------------------------------

TWO_FRAMES = "# General\nNumber of frames\t2\nEnddiastole time\t0\nEndsystole time\t300\n# Timestamps\n0\n300\n"


def two_frames(path, header=TWO_FRAMES, method=zipfile.ZIP_DEFLATED, names=("p_00.ucd", "p_01.ucd")):
    ids = np.arange(8)
    with zipfile.ZipFile(path, "w", method) as z:
        z.writestr("p_header.txt", header)
        for name in names:
            z.writestr(name, ucd_text(ids, ids))
    return path


def patched_headers(data: bytes, local: int, central: int, patch) -> bytes:
    """Apply patch(bytearray, offset) to a field of every local and central zip header."""
    out = bytearray(data)
    for signature, offset in ((b"PK\x03\x04", local), (b"PK\x01\x02", central)):
        i = out.find(signature)
        while i >= 0:
            patch(out, i + offset)
            i = out.find(signature, i + 4)
    return bytes(out)


def test_tomtec_zip_corrupt_files(tmp_path):
    good = two_frames(tmp_path / "good.zip").read_bytes()
    for name, data in [("cut", good[:len(good) // 2]), ("text", b"not a zip at all"), ("empty", b"")]:
        refused(tmp_path / f"{name}.UCD.data.zip", data, rf"{name}\.UCD\.data\.zip: is not a readable zip file \('File "
                                                         r"is not a zip file'\): it is truncated or corrupt",
                read_tomtec_zip)
    stored = bytearray(two_frames(tmp_path / "s.zip", method=zipfile.ZIP_STORED).read_bytes())
    stored[stored.index(b"0.1\t0.1") + 2] ^= 1  # a data byte: the CRC no longer matches
    refused(tmp_path / "crc.UCD.data.zip", bytes(stored), r"crc\.UCD\.data\.zip/p_00\.ucd: cannot be read from the zip "
                                                          r"\(\"Bad CRC-32 for file 'p_00\.ucd'\"\)", read_tomtec_zip)
    deflated = bytearray(good)
    deflated[deflated.index(b"p_00.ucd") + 12] ^= 0xFF  # the deflate stream
    refused(tmp_path / "z.UCD.data.zip", bytes(deflated), r"z\.UCD\.data\.zip/p_00\.ucd: cannot be read from the zip "
                                                          r"\(.*\): the zip is truncated or corrupt", read_tomtec_zip)

    def method(out, at):
        out[at:at + 2] = struct.pack("<H", 99)

    def encrypted(out, at):
        out[at] |= 1
    refused(tmp_path / "m.UCD.data.zip", patched_headers(good, 8, 10, method),
            r"m\.UCD\.data\.zip/p_header\.txt: uses zip compression method 99, which cannot be read", read_tomtec_zip)
    refused(tmp_path / "e.UCD.data.zip", patched_headers(good, 6, 8, encrypted),
            r"e\.UCD\.data\.zip/p_header\.txt: is encrypted; export the sequence without a password", read_tomtec_zip)


def test_tomtec_zip_bomb_is_capped(tmp_path):
    import tracemalloc
    path = two_frames(tmp_path / "bomb.UCD.data.zip", names=("p_00.ucd",))
    with zipfile.ZipFile(path, "a", zipfile.ZIP_DEFLATED) as z, z.open("p_01.ucd", "w", force_zip64=True) as f:
        for _ in range(100):  # 100 MiB of zeros in about 100 KB
            f.write(bytes(1 << 20))
    assert path.stat().st_size < 1 << 20
    tracemalloc.start()
    try:
        refused(path, path.read_bytes(), r"bomb\.UCD\.data\.zip/p_01\.ucd: inflates to more than 64 MiB, far more than "
                                         r"any frame: the zip is corrupt \(or a zip bomb\)", read_tomtec_zip)
        assert tracemalloc.get_traced_memory()[1] < 400 << 20
    finally:
        tracemalloc.stop()


def test_tomtec_zip_total_cap(tmp_path, monkeypatch):
    from rv_parcellation.core.io import ucd
    path = two_frames(tmp_path / "t.UCD.data.zip")
    monkeypatch.setattr(ucd, "TOTAL_CAP", 1000)
    refused(path, path.read_bytes(), r"t\.UCD\.data\.zip/p_01\.ucd: inflates to more than what is left of the 1000 "
                                     r"bytes that all members may inflate to together", read_tomtec_zip)


@pytest.mark.parametrize("header, names, pattern", [
    (TWO_FRAMES.replace("\n300\n", "\nnan\n"), None, r"p_header\.txt: line 7: timestamp 'nan' is not a finite number"),
    (TWO_FRAMES.replace("\n300\n", "\n1e999\n"), None, r"p_header\.txt: line 7: timestamp '1e999' is not a finite"),
    (TWO_FRAMES.replace("Endsystole time\t300", "Endsystole time\tinf"), None,
     r"z\.UCD\.data\.zip: header property 'Endsystole time' is 'inf', not a finite number"),
    (TWO_FRAMES.replace("Number of frames\t2", "Number of frames\tNaN"), None, r"'Number of frames' is 'NaN', not a"),
    (TWO_FRAMES, ("p_1.ucd", "p_01.ucd"), r"z\.UCD\.data\.zip: holds two frames numbered '1': 'p_01\.ucd' and 'p_1"),
])
def test_tomtec_zip_bad_header_or_names(tmp_path, header, names, pattern):
    path = two_frames(tmp_path / "z.UCD.data.zip", header, names=names or ("p_00.ucd", "p_01.ucd"))
    refused(path, path.read_bytes(), pattern, read_tomtec_zip)


def test_tomtec_zip_odd_but_readable(tmp_path):
    """Undecodable header bytes and duplicated properties are tolerated; frame numbers of any length sort as
    numbers; member names are never used as paths."""
    header = TWO_FRAMES.replace("# General\n", "# General\nK\xe9y \xff\tv\nNumber of frames\t2\n")
    names = ("../../etc/p_" + "0" * 5000 + "1.ucd", "/abs/p_0.ucd")
    before = sorted(tmp_path.rglob("*"))
    seq = read_tomtec_zip(two_frames(tmp_path / "o.UCD.data.zip", header, names=names))
    assert seq.frame_names == (names[1], names[0]) and seq.frames_mm.shape == (2, 8, 3)
    assert sorted(tmp_path.rglob("*")) == sorted(before + [tmp_path / "o.UCD.data.zip"])

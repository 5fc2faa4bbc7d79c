"""The tests' shared helpers: analytic surfaces built with numpy, generated files, the shared data."""
from pathlib import Path

import numpy as np
import pytest
from scipy.spatial import ConvexHull

from rv_parcellation.core.landmarks import Landmarks


def uv_sphere(radius_mm: float = 30.0, n_lon: int = 48, n_lat: int = 24):
    """Closed outward UV sphere: (vertices_mm, faces). n_lat even gives an equator ring (row n_lat/2)."""
    theta = np.linspace(0, np.pi, n_lat + 1)[1:-1]  # polar angle of the rings
    phi = np.arange(n_lon) * 2 * np.pi / n_lon
    t, p = np.meshgrid(theta, phi, indexing="ij")
    t, p = t.ravel(), p.ravel()
    ring = np.column_stack([np.sin(t) * np.cos(p), np.sin(t) * np.sin(p), np.cos(t)])
    vertices = radius_mm * np.vstack([[0, 0, 1], ring, [0, 0, -1]])
    idx = lambda i, j: 1 + i * n_lon + (j % n_lon)  # noqa: E731
    faces = [(0, idx(0, j), idx(0, j + 1)) for j in range(n_lon)]
    for i in range(n_lat - 2):
        for j in range(n_lon):
            a, b, c, d = idx(i, j), idx(i + 1, j), idx(i + 1, j + 1), idx(i, j + 1)
            faces += [(a, b, c), (a, c, d)]
    south = len(vertices) - 1
    faces += [(south, idx(n_lat - 2, j + 1), idx(n_lat - 2, j)) for j in range(n_lon)]
    return vertices, np.array(faces, dtype=np.int64)


def equator_landmarks(n_lon: int = 48, n_lat: int = 24) -> Landmarks:
    """Single-vertex landmarks 120° apart on the equator of ``uv_sphere`` (n_lon divisible by 3)."""
    row = n_lat // 2 - 1
    at = lambda k: np.array([1 + row * n_lon + k * n_lon // 3])  # noqa: E731
    return Landmarks(apex=at(0), tricuspid=at(1), pulmonary=at(2))


def write_tomtec_zip(path, frames_mm, faces, times_ms, ed_ms=None, es_ms=None, stem="subject"):
    """A TomTec-style *.UCD.data.zip of frames in correspondence: a header and one AVS UCD per frame."""
    import zipfile

    header = [f"# General\nNumber of frames\t{len(frames_mm)}"]
    header += [f"Enddiastole time\t{ed_ms}"] if ed_ms is not None else []
    header += [f"Endsystole time\t{es_ms}"] if es_ms is not None else []
    header += ["# Timestamps"] + [f"{t:g}" for t in times_ms]
    with zipfile.ZipFile(path, "w", zipfile.ZIP_DEFLATED) as z:
        z.writestr(f"{stem}_header.txt", "\n".join(header) + "\n")
        for k, vertices in enumerate(frames_mm):
            rows = [f"{len(vertices)} {len(faces)} 0 0 0"]
            rows += [f"{i + 1} {x!r} {y!r} {z!r}" for i, (x, y, z) in enumerate(np.asarray(vertices).tolist())]
            rows += [f"{j + 1} 0 tri {a + 1} {b + 1} {c + 1}" for j, (a, b, c) in enumerate(np.asarray(faces).tolist())]
            z.writestr(f"{stem}_{k:02d}.ucd", "\n".join(rows) + "\n")
    return path


def capsule(radius_mm: float = 20.0, half_length_mm: float = 30.0, n_lon: int = 48, n_cap: int = 12,
            n_side: int = 30):
    """Closed outward capsule along z: a cylinder of ``radius_mm`` between z = ±``half_length_mm``, closed by
    two hemispheres. Returns (vertices_mm, faces, side_wall (m,) bool: faces of the cylinder part)."""
    cap = np.linspace(0.0, np.pi / 2, n_cap + 1)[1:]  # polar angle from the pole to the cylinder's edge
    z_south = -half_length_mm - radius_mm * np.cos(cap)
    z_side = np.linspace(-half_length_mm, half_length_mm, n_side + 1)[1:-1]
    z_north = half_length_mm + radius_mm * np.cos(cap[::-1])
    r = np.concatenate([radius_mm * np.sin(cap), np.full(len(z_side), radius_mm), radius_mm * np.sin(cap[::-1])])
    z = np.concatenate([z_south, z_side, z_north])
    phi = np.arange(n_lon) * 2 * np.pi / n_lon
    rings = np.stack([np.column_stack([ri * np.cos(phi), ri * np.sin(phi), np.full(n_lon, zi)])
                      for ri, zi in zip(r, z)])
    n_rings = len(z)
    end = half_length_mm + radius_mm
    vertices = np.vstack([[0, 0, -end], rings.reshape(-1, 3), [0, 0, end]])
    idx = lambda i, j: 1 + i * n_lon + (j % n_lon)  # noqa: E731
    faces = [(0, idx(0, j + 1), idx(0, j)) for j in range(n_lon)]
    for i in range(n_rings - 1):
        for j in range(n_lon):
            a, b, c, d = idx(i, j), idx(i, j + 1), idx(i + 1, j + 1), idx(i + 1, j)
            faces += [(a, b, c), (a, c, d)]
    north = len(vertices) - 1
    faces += [(north, idx(n_rings - 1, j), idx(n_rings - 1, j + 1)) for j in range(n_lon)]
    faces = np.array(faces, dtype=np.int64)
    centroid_z = vertices[faces].mean(axis=1)[:, 2]
    return vertices, faces, np.abs(centroid_z) < half_length_mm


def cap_landmarks(vertices_mm: np.ndarray, valve_above_z_mm: float) -> Landmarks:
    """Apex at the lowest vertex; the vertices above ``valve_above_z_mm`` split by the sign of x into the
    tricuspid (x < 0) and the pulmonary (x >= 0) valve."""
    top = np.flatnonzero(vertices_mm[:, 2] > valve_above_z_mm)
    return Landmarks(apex=np.array([int(np.argmin(vertices_mm[:, 2]))]), tricuspid=top[vertices_mm[top, 0] < 0],
                     pulmonary=top[vertices_mm[top, 0] >= 0])


def write_phantom_pair(folder, phantom) -> tuple:
    """The phantom's ED and ES frames as ed.vtk and es.vtk, its landmarks as lm.json: (ed, es, lm) paths."""
    from rv_parcellation.core.io import write_vtk_polydata
    from rv_parcellation.core.landmarks import save_landmarks_json

    ed, es, lm = folder / "ed.vtk", folder / "es.vtk", folder / "lm.json"
    write_vtk_polydata(ed, phantom.ed_vertices_mm, phantom.faces)
    write_vtk_polydata(es, phantom.es_vertices_mm, phantom.faces)
    save_landmarks_json(lm, phantom.landmarks)
    return ed, es, lm


def write_tomtec_obj_export(folder, frames_mm, faces, times_ms, ed_ms, es_ms, stem="Subject 1", extra_times=0,
                            curve=None, report=True, first_number=0):
    """A folder laid out as TomTec 4D RV-Function's OBJ export: ``<stem>_NNN.obj`` frames, ``<stem>_header.txt``
    (tab-separated times with units, then '#Timestamps', ``extra_times`` more than the frames, as the
    exports list the clip's next beat; frames numbered from ``first_number``, timestamp NNN for frame NNN)
    and, with ``report``, ``<stem>.txt``: TomTec's EDV, ESV and EF and its
    volume curve ``curve = (times_ms, volumes_ml)`` (default: the frames' own volumes at their times)."""
    from pathlib import Path

    from rv_parcellation.core.io import write_obj
    from rv_parcellation.core.mesh.volume import enclosed_volume_ml

    folder = Path(folder)
    folder.mkdir(parents=True, exist_ok=True)
    for k, vertices in enumerate(frames_mm):
        write_obj(folder / f"{stem}_{k + first_number:03d}.obj", vertices, faces)
    step = float(np.median(np.diff(times_ms)))
    before = [times_ms[0] - step * (first_number - j) for j in range(first_number)]  # timestamps of no frame
    stamps = before + list(times_ms) + [times_ms[-1] + step * (j + 1) for j in range(extra_times)]
    header = ["#Timing Information", "Average RR Duration\t\t800\t\tms", f"Enddiastole time   \t\t{ed_ms:g}\t\tms",
              f"Endsystole time    \t\t{es_ms:g}\t\tms", "", "", "#Timestamps"] + [f"{t:g}\t\tms" for t in stamps]
    (folder / f"{stem}_header.txt").write_text("\n".join(header) + "\n")
    if report:
        if curve is None:
            curve = (np.asarray(times_ms), np.array([enclosed_volume_ml(v, faces) for v in frames_mm]))
        t, v = curve
        edv, esv = float(np.max(v)), float(np.min(v))
        lines = ["Timing Information", "=" * 58, f"Enddiastolic frame time,{ed_ms:g},ms", "", "Results", "=" * 58,
                 "Global", "-" * 58, f"EDV,{edv:.2f},ml", f"ESV,{esv:.2f},ml", f"SV,{edv - esv:.2f},ml",
                 f"EF,{100 * (edv - esv) / edv:.2f},%", "", "Curves", "=" * 58, "Global", "Global", "Unit [ml]",
                 "Time [ ms]," + ",".join(f"{x:6.2f}" for x in t) + ",",
                 " Segment Global," + ",".join(f"{x:6.2f}" for x in v) + ","]
        (folder / f"{stem}.txt").write_text("\n".join(lines) + "\n")
    return folder


def rotation(angles_rad) -> np.ndarray:
    a, b, c = angles_rad
    rx = np.array([[1, 0, 0], [0, np.cos(a), -np.sin(a)], [0, np.sin(a), np.cos(a)]])
    ry = np.array([[np.cos(b), 0, np.sin(b)], [0, 1, 0], [-np.sin(b), 0, np.cos(b)]])
    rz = np.array([[np.cos(c), -np.sin(c), 0], [np.sin(c), np.cos(c), 0], [0, 0, 1]])
    return rz @ ry @ rx


def sphere_with_polar_landmarks(n_lon=96, n_lat=48, valve_polar_deg=20.0):
    """Apex at the south pole, the valves the two halves (x < 0, x >= 0) of the cap within
    ``valve_polar_deg`` of the north pole."""
    v, f = uv_sphere(30.0, n_lon, n_lat)
    return v, f, cap_landmarks(v, 30.0 * np.cos(np.radians(valve_polar_deg)))


SHARED_DATA = Path(__file__).resolve().parents[2].parent / "shared" / "data"


RADIUS_MM = 30.0


# Two holes near the north pole: (polar angle of the centre, azimuth, angular radius in degrees, ring vertices).
HOLES = ((30.0, 0.0, 25.0, 32), (30.0, 180.0, 14.0, 20))


def sphere(n: int = 500, radius_mm: float = RADIUS_MM, centre_mm=(0.0, 0.0, 0.0)):
    """A closed, outward-oriented sphere surface of n vertices."""
    directions = fibonacci_directions(n)
    return radius_mm * directions + np.asarray(centre_mm), hull_surface(directions)


def sphere_with_holes(n: int = 1500, radius_mm: float = RADIUS_MM, holes=HOLES, margin_deg: float = 4.0):
    """A sphere with circular holes; returns vertices, faces and each hole's ring vertex indices.

    Each ring is exactly on its circle, and no other vertex lies within margin_deg of it, so that the
    hull's facet over the ring is the flat cap that is removed.
    """
    directions = fibonacci_directions(n)
    keep = np.ones(n, dtype=bool)
    rings = []
    for polar, azimuth, angle, _ in holes:
        keep &= directions @ unit(polar, azimuth) < np.cos(np.radians(angle + margin_deg))
    points = [directions[keep]]
    start = int(keep.sum())
    for polar, azimuth, angle, count in holes:
        c = unit(polar, azimuth)
        u = np.cross(c, [0.0, 1.0, 0.0] if abs(c[1]) < 0.9 else [1.0, 0.0, 0.0])
        u /= np.linalg.norm(u)
        w = np.cross(c, u)
        phi = 2 * np.pi * np.arange(count) / count
        a = np.radians(angle)
        points.append(np.cos(a) * c + np.sin(a) * (np.outer(np.cos(phi), u) + np.outer(np.sin(phi), w)))
        rings.append(np.arange(start, start + count))
        start += count
    directions = np.vstack(points)
    faces = hull_surface(directions)
    for ring in rings:
        faces = faces[~np.all(np.isin(faces, ring), axis=1)]
    return radius_mm * directions, faces, rings


def cube_patches(side_mm: float = 20.0, k: int = 4, inward=(1, 3, 4)):
    """A cube surface as 6 separate k x k patches: seam vertices duplicated, some patches wound inward."""
    vertices, faces = [], []
    s = np.linspace(0.0, side_mm, k + 1)
    uu, vv = (g.ravel() for g in np.meshgrid(s, s, indexing="ij"))
    grid = np.arange((k + 1) ** 2).reshape(k + 1, k + 1)
    quads = np.column_stack([grid[:-1, :-1].ravel(), grid[1:, :-1].ravel(), grid[1:, 1:].ravel(),
                             grid[:-1, 1:].ravel()])
    patch_faces = np.vstack([quads[:, [0, 1, 2]], quads[:, [0, 2, 3]]])
    offset = 0
    for p, (axis, level) in enumerate((a, side) for a in range(3) for side in (0.0, side_mm)):
        xyz = np.empty((uu.size, 3))
        others = [i for i in range(3) if i != axis]
        xyz[:, axis], xyz[:, others[0]], xyz[:, others[1]] = level, uu, vv
        patch = patch_faces.copy()
        normal_sign = np.sign(np.cross(*(xyz[patch[0, 1:]] - xyz[patch[0, 0]]))[axis])
        outward_sign = 1.0 if level > 0 else -1.0
        if (normal_sign == outward_sign) == (p in inward):
            patch = patch[:, [0, 2, 1]]
        vertices.append(xyz + 1e-7 * np.sin(np.arange(xyz.size)).reshape(xyz.shape))  # seams off by ~1e-7 mm
        faces.append(patch + offset)
        offset += uu.size
    return np.vstack(vertices) + 5.0, np.vstack(faces)


def read_shared_mesh(name: str):
    """Vertices and faces of a shared VTK file, or skip when the data or the reader are missing."""
    path = SHARED_DATA / "tomtec_synthetic" / name
    if not path.is_file():
        pytest.skip(f"shared test data not found at {path} (a fresh checkout has no ../shared)")
    try:
        from rv_parcellation.core.io import read_mesh
    except ImportError:
        pytest.skip("rv_parcellation.core.io.read_mesh is not available yet")
    mesh = read_mesh(path)
    if isinstance(mesh, tuple):
        return np.asarray(mesh[0]), np.asarray(mesh[1])
    return np.asarray(mesh.vertices_mm), np.asarray(mesh.faces)


def unit(polar_deg: float, azimuth_deg: float) -> np.ndarray:
    p, a = np.radians(polar_deg), np.radians(azimuth_deg)
    return np.array([np.sin(p) * np.cos(a), np.sin(p) * np.sin(a), np.cos(p)])


def fibonacci_directions(n: int) -> np.ndarray:
    i = np.arange(n) + 0.5
    z = 1 - 2 * i / n
    phi = np.pi * (1 + 5**0.5) * i
    r = np.sqrt(1 - z**2)
    return np.column_stack([r * np.cos(phi), r * np.sin(phi), z])


def hull_surface(points: np.ndarray) -> np.ndarray:
    """Outward-oriented triangles of the convex hull of points around the origin."""
    faces = ConvexHull(points).simplices.astype(np.int64)
    a, b, c = (points[faces[:, i]] for i in range(3))
    inward = np.einsum("ij,ij->i", np.cross(b - a, c - a), a + b + c) < 0
    faces[inward] = faces[inward][:, [0, 2, 1]]
    return faces

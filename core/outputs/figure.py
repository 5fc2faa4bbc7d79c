"""A picture to check a parcellation: the surface coloured by region, seen from both sides (PNG).

Rendered here with numpy (orthographic z-buffer, flat shading) so that it needs no plotting library and
no display. Each pixel takes the region of the smallest of the three distances interpolated at that
point of the surface, so the borders are drawn where the method puts them; they are outlined in dark.
"""
from __future__ import annotations

import struct
import zlib
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from ..mesh.topology import ranks_within
from ..parcellation.clipping import REGION_LABELS, REGIONS

REGION_RGB = {"inlet": (40, 90, 230), "outflow": (240, 110, 20), "apical": (40, 180, 60)}  # as in Blender
VALVE_RGB = (150, 150, 150)
BACKGROUND_RGB = (255, 255, 255)
BORDER_MM = 0.5  # where the two smallest distances differ by less than this, the pixel is a border


def render_regions(vertices_mm: np.ndarray, faces: np.ndarray, distances_mm: np.ndarray,
                   valve_faces: np.ndarray | None = None, height_px: int = 420) -> np.ndarray:
    """Picture of the regions on a surface: two views side by side, front and back along its thinnest axis.

    The long axis of the surface is vertical, the apex (the vertex of smallest d_a) at the bottom;
    orthographic views, flat shading. Each pixel takes the region of the smallest of the three distances
    interpolated there: inlet blue, RVOT orange, apical green; where the two smallest differ by less than
    :data:`BORDER_MM` the pixel is dark (a border); valve faces are grey.

    Parameters
    ----------
    vertices_mm : (n, 3) float array
        Surface vertices (mm).
    faces : (m, 3) int array
        Triangles, 0-based, oriented outward (only faces turned towards the viewer are drawn).
    distances_mm : (n, 3) float array
        d_t, d_p, d_a per vertex (mm), as :meth:`.geodesics.SurfaceDistances.as_columns` gives them.
    valve_faces : (m,) bool array, optional
        Faces drawn grey.
    height_px : int
        Image height (pixels); each view's width follows from the surface's proportions.

    Returns
    -------
    (height_px, w, 3) uint8 array
        RGB image on a white background.
    """
    return _region_views(vertices_mm, faces, distances_mm, valve_faces, height_px).image


@dataclass(frozen=True)
class _Views:
    """Two rendered views side by side, their scale and whether a valve face is seen."""

    image: np.ndarray
    px_per_mm: float
    valves_seen: bool


def _region_views(vertices_mm, faces, distances_mm, valve_faces, height_px: int) -> _Views:
    distances_mm = np.asarray(distances_mm, dtype=np.float64)
    faces = np.asarray(faces, dtype=np.int64)
    palette = np.array([REGION_RGB[r] for r in REGIONS], dtype=np.float64)
    valve = None if valve_faces is None else np.asarray(valve_faces, dtype=bool)
    views, rasters, seen = [], _rasters(vertices_mm, faces, int(np.argmin(distances_mm[:, 2])), height_px), False
    for raster in rasters:
        field = np.einsum("ij,ijc->ic", raster.weights, distances_mm[faces[raster.face]])  # (pixels, 3)
        colour = palette[np.argmin(field, axis=1)]
        ordered = np.sort(field, axis=1)
        colour[ordered[:, 1] - ordered[:, 0] < BORDER_MM] = 30.0
        if valve is not None:
            on_valve = valve[raster.face]
            colour[on_valve] = VALVE_RGB
            seen = seen or bool(on_valve.any())
        views.append(raster.paint(colour))
    return _Views(np.concatenate(views, axis=1), rasters[0].px_per_mm, seen)


def regions_figure(path, vertices_mm: np.ndarray, faces: np.ndarray, distances_mm: np.ndarray,
                   valve_faces: np.ndarray | None = None, volumes_ml: dict | None = None,
                   ef_percent: dict | None = None, title: str = "", height_px: int = 420) -> Path:
    """The regions picture with what a reader needs: title, both views, regional volumes, EF, scale bar.

    Parameters
    ----------
    path : str or Path
        The PNG to write.
    vertices_mm, faces, distances_mm, valve_faces, height_px
        As :func:`render_regions` (the views).
    volumes_ml : dict, optional
        Region -> volume (ml), printed in the legend with the total.
    ef_percent : dict, optional
        Region (and 'total') -> ejection fraction (%), printed beside the volumes.
    title : str
        The line above the views (subject and frame).

    Returns
    -------
    Path
    """
    from .canvas import Canvas
    from .charts import TEXT_RGB, TITLE_PX, legend, legend_width_px

    views = _region_views(vertices_mm, faces, distances_mm, valve_faces, height_px)
    h, w = views.image.shape[:2]
    entries = []
    for region in REGIONS:
        text = REGION_LABELS[region]
        if volumes_ml is not None:
            text += f" {volumes_ml[region]:.1f} ml"
        if ef_percent is not None:
            text += f", EF {ef_percent[region]:.1f}%"
        entries.append((text, REGION_RGB[region]))
    if views.valves_seen:
        entries.append(("Valves", VALVE_RGB))
    top = 34
    canvas = Canvas(int(max(w, legend_width_px(entries) + 24)), top + h + 72)
    left = 0.5 * (canvas.width_px - w)
    canvas.text(0.5 * canvas.width_px, 20, title or "Regions", TITLE_PX, TEXT_RGB, "center", "middle")
    canvas.image(left, top, views.image)
    for k, label in enumerate(("view A", "view B (turned 180°)")):
        canvas.text(left + (k + 0.5) * w / 2, top + h - 4, label, 10, (110, 110, 110), "center", "bottom")
    scale_bar(canvas, left + w - 12, top + h + 6, views.px_per_mm, w / 2)  # below the views: never on the surface
    legend(canvas, 0.5 * canvas.width_px, top + h + 26, entries, bars=True)
    summary = []
    if volumes_ml is not None:
        summary.append(f"total {sum(volumes_ml[r] for r in REGIONS):.1f} ml")
    if ef_percent is not None and "total" in ef_percent:
        summary.append(f"EF {ef_percent['total']:.1f}%")
    if summary:
        canvas.text(0.5 * canvas.width_px, top + h + 52, ", ".join(summary), 11, TEXT_RGB, "center", "middle")
    return canvas.save(path)


def scale_bar(canvas, right_px: float, y_px: float, px_per_mm: float, view_px: float) -> None:
    """A bar of a round length (mm) ending at ``right_px`` on the line ``y_px``, at most a quarter of a view
    wide, its length written left of it: one line of text high, to be set below a picture, not on it."""
    from .charts import TEXT_RGB

    length = next((mm for mm in (100, 50, 20, 10, 5, 2, 1) if mm * px_per_mm <= 0.25 * view_px), 1)
    bar = length * px_per_mm
    canvas.fill_rect(right_px - bar, y_px - 2, right_px, y_px + 1, TEXT_RGB)
    canvas.text(right_px - bar - 4, y_px, f"{length} mm", 10, TEXT_RGB, "right", "middle")


def render_face_colours(vertices_mm: np.ndarray, faces: np.ndarray, face_rgb: np.ndarray, apex_vertex: int,
                        height_px: int = 420) -> np.ndarray:
    """Picture of a surface whose faces have given colours, from both sides as :func:`render_regions` draws it.

    Parameters
    ----------
    vertices_mm : (n, 3) float array
        Surface vertices (mm).
    faces : (m, 3) int array
        Triangles, 0-based, oriented outward.
    face_rgb : (m, 3) float array
        Colour of each face, 0-255 (flat shading is applied on top).
    apex_vertex : int
        The vertex drawn at the bottom.
    height_px : int
        Image height (pixels).

    Returns
    -------
    (height_px, w, 3) uint8 array
        RGB image on a white background.
    """
    return face_colour_views(vertices_mm, faces, face_rgb, apex_vertex, height_px).image


def face_colour_views(vertices_mm, faces, face_rgb, apex_vertex: int, height_px: int = 420) -> _Views:
    """:func:`render_face_colours` with the views' scale (px per mm), for a scale bar."""
    face_rgb = np.asarray(face_rgb, dtype=np.float64)
    rasters = _rasters(vertices_mm, faces, apex_vertex, height_px)
    return _Views(np.concatenate([raster.paint(face_rgb[raster.face]) for raster in rasters], axis=1),
                  rasters[0].px_per_mm, False)


@dataclass(frozen=True)
class _Raster:
    """One rasterised view: the image size, each drawn pixel's face, barycentric weights and shade."""

    shape: tuple[int, int]
    pixels: np.ndarray  # (k,) flat pixel indices
    face: np.ndarray  # (k,) the face seen there
    weights: np.ndarray  # (k, 3) barycentric weights of the point seen
    shade: np.ndarray  # (k,) flat-shading factor
    px_per_mm: float = 1.0  # the view's scale

    def paint(self, colour: np.ndarray) -> np.ndarray:
        """The view's RGB image with ``colour`` (k, 3), 0-255, at the drawn pixels, shaded."""
        image = np.full((*self.shape, 3), BACKGROUND_RGB, dtype=np.uint8)
        image.reshape(-1, 3)[self.pixels] = np.clip(colour * self.shade[:, None], 0, 255).astype(np.uint8)
        return image


def view_frame(vertices_mm: np.ndarray, apex_vertices) -> np.ndarray:
    """The frame of the figures' first view (view A): rows right, up and towards the viewer, right-handed.

    The viewer looks along the surface's thinnest axis, its longest axis up and the apex (the mean of
    ``apex_vertices``, indices) at the bottom; view B is turned 180° about the up axis.

    Returns
    -------
    (3, 3) ndarray
        Unit rows right, up, towards the viewer; determinant +1.
    """
    v = np.asarray(vertices_mm, dtype=np.float64)
    centred = v - v.mean(axis=0)
    longest, middle, thinnest = np.linalg.svd(centred, full_matrices=False)[2]
    up = -longest if centred[np.atleast_1d(np.asarray(apex_vertices, dtype=np.int64))].mean(axis=0) @ longest > 0 \
        else longest
    # right-handed: with the viewing axis's sign left to the SVD, a left-handed frame mirrored the view and
    # drew the faces turned away from the viewer (the far wall from inside), wrong wherever two layers overlap
    return np.array([middle, up, np.cross(middle, up)])


def _rasters(vertices_mm: np.ndarray, faces: np.ndarray, apex_vertex: int, height_px: int) -> list[_Raster]:
    """The front and back views along the surface's thinnest axis, long axis vertical, apex at the bottom
    (:func:`view_frame`)."""
    v = np.asarray(vertices_mm, dtype=np.float64)
    faces = np.asarray(faces, dtype=np.int64)
    right, up, towards = view_frame(v, apex_vertex)
    centred = v - v.mean(axis=0)
    return [_rasterise(centred @ np.array([right * s, up, towards * s]).T, faces, height_px) for s in (1.0, -1.0)]


def _rasterise(p: np.ndarray, faces: np.ndarray, height_px: int) -> _Raster:
    """Orthographic view down -z of points p (x right, y up, z towards the viewer), vectorised.

    Every (face, pixel of its bounding box) pair is a candidate; candidates inside their face keep the
    nearest face per pixel (a z-buffer by sorting), processed in chunks so that memory stays bounded.
    """
    margin = 0.05 * np.ptp(p[:, 1])
    lo, hi = p[:, :2].min(axis=0) - margin, p[:, :2].max(axis=0) + margin
    scale = (height_px - 1) / (hi[1] - lo[1])
    width_px = int(np.ceil((hi[0] - lo[0]) * scale)) + 1
    xy = (p[:, :2] - lo) * scale
    xy[:, 1] = height_px - 1 - xy[:, 1]
    tri = p[faces]
    normal = np.cross(tri[:, 1] - tri[:, 0], tri[:, 2] - tri[:, 0])
    shade = 0.35 + 0.65 * np.abs(normal[:, 2]) / np.maximum(np.linalg.norm(normal, axis=1), 1e-300)
    front = np.flatnonzero(normal[:, 2] > 0)  # faces turned towards the viewer (closed surface)
    corners = xy[faces[front]]  # (F, 3, 2)
    low = np.clip(np.floor(corners.min(axis=1)).astype(np.int64), 0, [width_px - 1, height_px - 1])
    high = np.clip(np.ceil(corners.max(axis=1)).astype(np.int64), 0, [width_px - 1, height_px - 1])
    box = high - low + 1
    count = box[:, 0] * box[:, 1]
    best_depth = np.full(height_px * width_px, -np.inf)
    best = np.full(height_px * width_px, -1, dtype=np.int64)  # candidate face (index into front)
    best_w = np.zeros((height_px * width_px, 3))
    for chunk in np.array_split(np.arange(len(front)), max(1, int(count.sum() // _CANDIDATES_PER_CHUNK) + 1)):
        k = np.repeat(chunk, count[chunk])
        local = ranks_within(count[chunk])
        px, py = low[k, 0] + local % box[k, 0], low[k, 1] + local // box[k, 0]
        w = _barycentric_many(corners[k], px, py)
        inside = np.all(w >= -1e-9, axis=1)
        k, px, py, w = k[inside], px[inside], py[inside], w[inside]
        z = np.einsum("ij,ij->i", w, tri[front[k], :, 2])
        pixel = py * width_px + px
        order = np.lexsort((-z, pixel))  # per pixel, the nearest first
        first = order[np.r_[True, pixel[order][1:] != pixel[order][:-1]]]
        nearer = z[first] > best_depth[pixel[first]]
        first = first[nearer]
        best_depth[pixel[first]], best[pixel[first]], best_w[pixel[first]] = z[first], k[first], w[first]
    drawn = np.flatnonzero(best >= 0)
    face = front[best[drawn]]
    return _Raster((height_px, width_px), drawn, face, best_w[drawn], shade[face], float(scale))


_CANDIDATES_PER_CHUNK = 2_000_000


def _barycentric_many(corners: np.ndarray, x: np.ndarray, y: np.ndarray) -> np.ndarray:
    """Barycentric weights (k, 3) of pixel centres (x, y) in 2-D triangles (k, 3, 2); -1 for degenerate ones."""
    (ax, ay), (bx, by), (cx, cy) = (corners[:, i].T for i in range(3))
    det = (by - cy) * (ax - cx) + (cx - bx) * (ay - cy)
    ok = np.abs(det) >= 1e-12
    det = np.where(ok, det, 1.0)
    w0 = ((by - cy) * (x - cx) + (cx - bx) * (y - cy)) / det
    w1 = ((cy - ay) * (x - cx) + (ax - cx) * (y - cy)) / det
    w = np.column_stack([w0, w1, 1 - w0 - w1])
    w[~ok] = -1.0
    return w


def write_png(path, image: np.ndarray) -> Path:
    """Write an RGB image as an 8-bit PNG (zlib only, no imaging library).

    Parameters
    ----------
    path : str or Path
        File to write; its folder must exist.
    image : (h, w, 3) uint8 array
        RGB pixels, row 0 at the top.

    Returns
    -------
    Path
        ``path``.
    """
    path = Path(path)
    h, w, _ = image.shape
    raw = b"".join(b"\x00" + image[row].tobytes() for row in range(h))

    def chunk(kind: bytes, data: bytes) -> bytes:
        return struct.pack(">I", len(data)) + kind + data + struct.pack(">I", zlib.crc32(kind + data) & 0xFFFFFFFF)

    header = struct.pack(">IIBBBBB", w, h, 8, 2, 0, 0, 0)
    path.write_bytes(b"\x89PNG\r\n\x1a\n" + chunk(b"IHDR", header) + chunk(b"IDAT", zlib.compress(raw, 6))
                     + chunk(b"IEND", b""))
    return path

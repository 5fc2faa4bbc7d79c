"""A picture to check a parcellation: the surface coloured by region, seen from both sides (PNG).

Rendered here with numpy (orthographic z-buffer, flat shading) so that it needs no plotting library and
no display. Each pixel takes the region of the smallest of the three distances interpolated at that
point of the surface, so the borders are drawn where the method puts them; they are outlined in dark.
"""
from __future__ import annotations

import struct
import zlib
from pathlib import Path

import numpy as np

from .clipping import REGIONS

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
    v = np.asarray(vertices_mm, dtype=np.float64)
    centred = v - v.mean(axis=0)
    axes = np.linalg.svd(centred, full_matrices=False)[2]  # rows: longest, middle, thinnest axis
    apex = np.argmin(np.asarray(distances_mm)[:, 2])
    if centred[apex] @ axes[0] > 0:  # apex at the bottom
        axes = -axes
    views = [_render_view(centred @ np.array([axes[1] * s, axes[0], axes[2] * s]).T, faces, distances_mm,
                          valve_faces, height_px) for s in (1.0, -1.0)]
    return np.concatenate(views, axis=1)


def _render_view(p: np.ndarray, faces: np.ndarray, distances_mm: np.ndarray, valve_faces, height_px: int):
    """Orthographic view down -z of points p (x right, y up, z towards the viewer)."""
    margin = 0.05 * np.ptp(p[:, 1])
    lo, hi = p[:, :2].min(axis=0) - margin, p[:, :2].max(axis=0) + margin
    scale = (height_px - 1) / (hi[1] - lo[1])
    width_px = int(np.ceil((hi[0] - lo[0]) * scale)) + 1
    xy = (p[:, :2] - lo) * scale
    xy[:, 1] = height_px - 1 - xy[:, 1]
    image = np.full((height_px, width_px, 3), BACKGROUND_RGB, dtype=np.uint8)
    depth = np.full((height_px, width_px), -np.inf)
    tri = p[faces]
    normal = np.cross(tri[:, 1] - tri[:, 0], tri[:, 2] - tri[:, 0])
    shade = 0.35 + 0.65 * np.abs(normal[:, 2]) / np.maximum(np.linalg.norm(normal, axis=1), 1e-300)
    palette = np.array([REGION_RGB[r] for r in REGIONS], dtype=np.float64)
    d = np.asarray(distances_mm, dtype=np.float64)
    for k in np.flatnonzero(normal[:, 2] > 0):  # faces turned towards the viewer (closed surface)
        corners = xy[faces[k]]
        x0, y0 = np.floor(corners.min(axis=0)).astype(int)
        x1, y1 = np.ceil(corners.max(axis=0)).astype(int)
        gx, gy = np.meshgrid(np.arange(max(x0, 0), min(x1, width_px - 1) + 1),
                             np.arange(max(y0, 0), min(y1, height_px - 1) + 1))
        w = _barycentric(corners, gx.ravel(), gy.ravel())
        inside = np.all(w >= -1e-9, axis=1)
        if not inside.any():
            continue
        w, px, py = w[inside], gx.ravel()[inside], gy.ravel()[inside]
        z = w @ tri[k, :, 2]
        nearer = z > depth[py, px]
        w, px, py, z = w[nearer], px[nearer], py[nearer], z[nearer]
        depth[py, px] = z
        if valve_faces is not None and valve_faces[k]:
            colour = np.tile(VALVE_RGB, (len(z), 1)).astype(np.float64)
        else:
            field = w @ d[faces[k]]  # (pixels, 3)
            ordered = np.sort(field, axis=1)
            colour = palette[np.argmin(field, axis=1)]
            colour[ordered[:, 1] - ordered[:, 0] < BORDER_MM] = 30.0
        image[py, px] = np.clip(colour * shade[k], 0, 255).astype(np.uint8)
    return image


def _barycentric(corners: np.ndarray, x: np.ndarray, y: np.ndarray) -> np.ndarray:
    """Barycentric weights (k, 3) of pixel centres in a 2-D triangle (zeros for a degenerate one)."""
    (ax, ay), (bx, by), (cx, cy) = corners
    det = (by - cy) * (ax - cx) + (cx - bx) * (ay - cy)
    if abs(det) < 1e-12:
        return np.full((len(x), 3), -1.0)
    w0 = ((by - cy) * (x - cx) + (cx - bx) * (y - cy)) / det
    w1 = ((cy - ay) * (x - cx) + (ax - cx) * (y - cy)) / det
    return np.column_stack([w0, w1, 1 - w0 - w1])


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

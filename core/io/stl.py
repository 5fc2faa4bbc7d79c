"""STL, ASCII and binary (binary recognised by its size 84 + 50 n, not by a 'solid' prefix); exactly identical
corner coordinates are merged into shared vertices."""
from __future__ import annotations

import re
from pathlib import Path

import numpy as np

from .mesh_data import TRUNCATED, MeshData, MeshFileError, make_mesh

_VERTEX = re.compile(rb"vertex\s+(\S+)\s+(\S+)\s+(\S+)", re.IGNORECASE)
_BINARY_ROW = np.dtype([("normal", "<f4", (3,)), ("corners", "<f4", (3, 3)), ("attribute", "<u2")])


def read_stl(path) -> MeshData:
    """Read an STL surface into shared vertices (first-occurrence order) and triangles."""
    name = Path(path).name
    data = Path(path).read_bytes()
    count = int(np.frombuffer(data, "<u4", 1, 80)[0]) if len(data) >= 84 else -1
    if count >= 0 and len(data) == 84 + 50 * count:
        corners = np.frombuffer(data, _BINARY_ROW, count, 84)["corners"].reshape(-1, 3)
    elif data.lstrip()[:5].lower() == b"solid" and b"\0" not in data:
        corners = _ascii_corners(data, name)
    elif count >= 0:
        raise MeshFileError(name, f"binary STL announces {count} triangles ({84 + 50 * count} bytes) but the file "
                                  f"ends at byte {len(data)}: {TRUNCATED}")
    else:
        raise MeshFileError(name, f"has {len(data)} bytes, fewer than a binary STL header, and is not ASCII STL: "
                                  f"{TRUNCATED}")
    vertices, first, inverse = np.unique(corners.astype(np.float64), axis=0, return_index=True, return_inverse=True)
    order = np.argsort(first)
    rank = np.empty_like(order)
    rank[order] = np.arange(len(order))
    return make_mesh(path, name, vertices[order], rank[inverse.reshape(-1)].reshape(-1, 3))


def _ascii_corners(data: bytes, name: str) -> np.ndarray:
    lines = data.count(b"\n") + 1
    if not re.search(rb"endsolid", data, re.IGNORECASE):
        raise MeshFileError(name, f"ASCII STL ends at line {lines} without 'endsolid': {TRUNCATED}")
    facets = len(re.findall(rb"\bendfacet\b", data, re.IGNORECASE))
    corners = _VERTEX.findall(data)
    if len(corners) != 3 * facets:
        raise MeshFileError(name, f"ASCII STL has {len(corners)} vertices for {facets} facets; every facet needs "
                                  "exactly 3; fix or re-export the file")
    try:
        return np.array(corners, dtype=np.float64)
    except ValueError:
        raise MeshFileError(name, "ASCII STL has a vertex coordinate that is not a number; fix or re-export the "
                                  "file") from None

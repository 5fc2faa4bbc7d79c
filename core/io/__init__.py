"""Mesh input/output: legacy VTK, AVS UCD (and TomTec UCD zips), OBJ, PLY and STL; numpy in, numpy out."""
from __future__ import annotations

from pathlib import Path

from .mesh_data import MeshData, MeshFileError
from .obj import read_obj, write_obj
from .ply import read_ply, write_ply
from .stl import read_stl, write_stl
from .ucd import TomtecSequence, read_tomtec_zip, read_ucd, write_ucd
from .vtk import read_vtk, write_vtk_polydata, write_vtk_tetra

READERS = {".vtk": read_vtk, ".obj": read_obj, ".ply": read_ply, ".stl": read_stl, ".ucd": read_ucd}
"""File extension (lower case) -> reader of one surface."""
WRITERS = {".obj": write_obj, ".ply": write_ply, ".stl": write_stl, ".ucd": write_ucd, ".vtk": write_vtk_polydata}
"""File extension (lower case) -> writer of one surface ``(path, vertices_mm, faces)``."""

__all__ = ["READERS", "WRITERS", "MeshData", "MeshFileError", "TomtecSequence", "read_mesh", "read_tomtec_zip",
           "require_file", "write_obj", "write_ply", "write_stl", "write_surface", "write_ucd", "write_vtk_polydata",
           "write_vtk_tetra", "written_suffix"]


def require_file(path) -> Path:
    """``path`` as a Path, or FileNotFoundError (an OSError: the command line names the path) when it is not
    an existing file."""
    path = Path(path)
    if not path.is_file():
        raise FileNotFoundError(2, "does not exist (or is not a file): check the path", str(path))
    return path


def written_suffix(path) -> str:
    """The extension a surface made from the file ``path`` is written with: that file's own (.vtk, .obj,
    .ply, .stl, .ucd); '.ucd' for a TomTec ``*.UCD.data.zip`` (the format of its frames)."""
    suffix = Path(path).suffix.lower()
    if suffix == ".zip":
        return ".ucd"
    return suffix if suffix in WRITERS else ".vtk"


def write_surface(path, vertices_mm, faces) -> None:
    """Write a triangle surface (n, 3) mm, (m, 3) in the format its extension names (:data:`WRITERS`)."""
    WRITERS[Path(path).suffix.lower()](path, vertices_mm, faces)


def read_mesh(path) -> MeshData:
    """Read a triangulated surface (mm), choosing the reader by the extension (case-insensitive).

    .vtk (:func:`.vtk.read_vtk`), .obj, .ply, .stl and .ucd (:func:`.ucd.read_ucd`); polygons are
    fan-triangulated.

    Parameters
    ----------
    path : str or Path
        The mesh file.

    Returns
    -------
    MeshData
        vertices_mm (n, 3) float64 (mm, as written in the file) and faces (m, 3) int64, 0-based, and
        the file's point and cell arrays.

    Raises
    ------
    MeshFileError
        The extension is not supported (for a '.zip' the message points to :func:`read_tomtec_zip`), or
        the file cannot be read as a surface.
    OSError
        The file cannot be opened.

    Examples
    --------
    >>> import tempfile
    >>> from pathlib import Path
    >>> from rv_parcellation.core.inputs.phantom import make_phantom
    >>> p = make_phantom(resolution=16)
    >>> tmp = tempfile.TemporaryDirectory()
    >>> path = Path(tmp.name) / "ed.ply"
    >>> write_surface(path, p.ed_vertices_mm, p.faces)
    >>> mesh = read_mesh(path)
    >>> import numpy as np
    >>> bool(np.array_equal(mesh.faces, p.faces) and np.allclose(mesh.vertices_mm, p.ed_vertices_mm))
    True
    >>> read_mesh(Path(tmp.name) / "ed.xyz")
    Traceback (most recent call last):
    ...
    rv_parcellation.core.errors.MeshFileError: ed.xyz: extension '.xyz' is not supported; ...
    >>> tmp.cleanup()
    """
    path = Path(path)
    reader = READERS.get(path.suffix.lower())
    if reader is None:
        hint = "; for a TomTec '*.UCD.data.zip' use read_tomtec_zip" if path.suffix.lower() == ".zip" else ""
        raise MeshFileError(path.name, f"extension '{path.suffix}' is not supported; use one of "
                                       f"{', '.join(READERS)}{hint}")
    return reader(path)

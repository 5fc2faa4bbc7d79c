"""An output folder that never ends half old, half new.

Results are written into a hidden staging folder first (inside the target, or beside it when the target
does not exist yet, so that moving is a rename on one file system) and moved into place only when every
file is written. Only the tool's own files are ever replaced or removed: those named by the previous
run's ``result.json`` (its ``"files"`` list) and the names this run writes. Links are never followed:
a name that exists as a symbolic link (even a dangling one) counts as existing and is replaced as a link,
never written through. Everything that can be checked before the work starts is checked in the
constructor, so a run refuses before computing rather than after.
"""
from __future__ import annotations

import json
import os
import shutil
import tempfile
from pathlib import Path

from .errors import OutputError, listed

MANIFEST = "result.json"
"""The file that lists the run's outputs (key ``"files"``); written last."""


def _exists(path: Path) -> bool:
    return os.path.lexists(path)  # True for a dangling link too


def previous_outputs(folder: Path) -> list[str]:
    """Names the previous run listed in ``result.json`` (a regular file; links are not read)."""
    manifest = folder / MANIFEST
    if not manifest.is_file() or manifest.is_symlink():
        return []
    try:
        files = json.loads(manifest.read_text(encoding="utf-8")).get("files", [])
    except (ValueError, OSError, AttributeError):
        return []
    return [name for name in files if isinstance(name, str) and name == Path(name).name and not name.startswith(".")]


class OutputFolder:
    """Stage files for ``target`` and move them into place with :meth:`commit`.

    Parameters
    ----------
    target : Path
        The output folder (made if needed; its parent must exist or be creatable).
    names : list of str
        The file names this run will write (plain names, no folders).
    overwrite : bool
        Replace the tool's own files from an earlier run; without it, a folder holding any of them is
        refused.

    Raises
    ------
    OutputError
        The target is a file, holds results (without ``overwrite``), has a folder where a result goes,
        or cannot be written.
    """

    def __init__(self, target, names: list[str], overwrite: bool = False):
        self.target = Path(target)
        self.names = list(names)
        if _exists(self.target) and not self.target.is_dir():
            raise OutputError(f"{self.target} exists and is not a folder: choose another --out")
        old = previous_outputs(self.target) if self.target.is_dir() else []
        self.stale = [n for n in old if n not in self.names]
        present = [n for n in dict.fromkeys(self.names + old) if _exists(self.target / n)]
        if present and not overwrite:
            raise OutputError(f"{self.target} already holds results ({listed(present)}): choose another --out "
                              "or add --overwrite")
        folders = [n for n in present if (self.target / n).is_dir() and not (self.target / n).is_symlink()]
        if folders:
            raise OutputError(f"{self.target / folders[0]} is a folder where a result file goes: move it away or "
                              "choose another --out")
        self.staging = self._make_staging()

    def _make_staging(self) -> Path:
        parent = self.target if self.target.is_dir() else self.target.parent
        try:
            parent.mkdir(parents=True, exist_ok=True)
            return Path(tempfile.mkdtemp(prefix=".rvparc-staging-", dir=parent))
        except OSError as error:
            raise OutputError(f"cannot write results to {self.target} ({error.strerror or error}): choose "
                              "another --out") from None

    def path(self, name: str) -> Path:
        """Where to write ``name`` now (inside the staging folder)."""
        return self.staging / name

    def commit(self) -> list[Path]:
        """Move the staged files into place, remove the previous run's other files; the final paths."""
        missing = [n for n in self.names if not (self.staging / n).is_file()]
        if missing:
            raise RuntimeError(f"output files were not written: {missing}")  # a bug, not the user's
        if not self.target.is_dir() and not _exists(self.target):
            os.replace(self.staging, self.target)  # a new folder: one rename
        else:
            for name in self.stale:
                if _exists(self.target / name) and not (self.target / name).is_dir():
                    os.unlink(self.target / name)
            for name in sorted(self.names, key=lambda n: n == MANIFEST):  # the manifest last
                os.replace(self.staging / name, self.target / name)
            self.discard()
        return [self.target / n for n in self.names]

    def discard(self) -> None:
        """Remove the staging folder (after a failure: the target is left as it was)."""
        shutil.rmtree(self.staging, ignore_errors=True)

    def __enter__(self) -> "OutputFolder":
        return self

    def __exit__(self, kind, error, trace) -> None:
        """On any failure: discard the staging folder; a file error names the final path, not the staged one."""
        if error is None:
            return
        self.discard()
        if isinstance(error, OSError) and error.filename and str(error.filename).startswith(str(self.staging)):
            error.filename = str(self.target / Path(error.filename).relative_to(self.staging))

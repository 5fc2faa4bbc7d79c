"""An output folder that never ends half old, half new.

Results are written into a hidden staging folder first (inside the target, or beside it when the target
does not exist yet, so that moving is a rename on one file system) and moved into place only when every
file is written. Only the tool's own files are ever replaced or removed: those named by the previous
run's ``result.json`` (its ``"files"`` list) and the names this run writes. Links are never followed:
a name that exists as a symbolic link (even a dangling one) counts as existing and is replaced as a link,
never written through, and a folder the tool makes inside its own (batch's ``subjects/<name>``) is refused
when it is a link. Everything that can be checked before the work starts is checked in the constructor,
so a run refuses before computing rather than after.

One run at a time writes a folder (:mod:`.folder_lock`); the staging folders and locks of runs that died
are removed by the next run into the folder, which says so. The move into place is undone if it fails
half way (a full disk, a file another program holds), so the folder is left as it was.
"""
from __future__ import annotations

import contextlib
import json
import os
import shutil
import tempfile
from pathlib import Path

from ..errors import OutputError, listed
from ..progress import teller
from .folder_lock import FolderLock, remove_stale_staging, staging_prefix

MANIFEST = "result.json"
"""The file that lists the run's outputs (key ``"files"``); written last."""


def _exists(path: Path) -> bool:
    return os.path.lexists(path)  # True for a dangling link too


def previous_outputs(folder: Path, manifest: str = MANIFEST) -> list[str]:
    """Names the previous run listed in its manifest, ``result.json`` unless named (a regular file; links are
    not read)."""
    manifest = folder / manifest
    if not manifest.is_file() or manifest.is_symlink():
        return []
    try:
        files = json.loads(manifest.read_text(encoding="utf-8")).get("files", [])
    except (ValueError, OSError, AttributeError):
        return []
    return [name for name in files if isinstance(name, str) and name == Path(name).name and not name.startswith(".")]


def _refuse_links(root: Path, target: Path) -> None:
    """OutputError if ``target`` or a folder between ``root`` and it is a symbolic link."""
    try:
        parts = target.relative_to(root).parts
    except ValueError:
        return
    here = root
    for part in parts:
        here = here / part
        if here.is_symlink():
            raise OutputError(f"{here} is a link: the tool never writes through links inside its output folder; "
                              "remove the link (results go into a folder of their own)")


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
    root : Path, optional
        A folder of the tool's own that holds ``target`` (batch's cohort folder): no folder between the two,
        nor ``target`` itself, may be a link.
    progress : callable, optional
        Told, one line each, what stale staging folders and locks of dead runs were removed.
    manifest : str
        The file of ``names`` whose ``"files"`` list names the previous run's outputs (written last):
        ``result.json``, or batch's ``batch.json`` (so that a batch never counts another command's
        files as its own).

    Raises
    ------
    OutputError
        The target is a file or a link inside ``root``, holds results (without ``overwrite``), has a
        folder where a result goes, is being written by another run, or cannot be written.
    """

    def __init__(self, target, names: list[str], overwrite: bool = False, root=None, progress=None,
                 manifest: str = MANIFEST):
        self.target = Path(target)
        self.names = list(names)
        self.manifest = manifest
        self.staging = None
        if root is not None:
            _refuse_links(Path(root), self.target)
        if _exists(self.target) and not self.target.is_dir():
            raise OutputError(f"{self.target} exists and is not a folder: choose another --out")
        old = previous_outputs(self.target, manifest) if self.target.is_dir() else []
        self.stale = [n for n in old if n not in self.names]
        present = [n for n in dict.fromkeys(self.names + old) if _exists(self.target / n)]
        if present and not overwrite:
            raise OutputError(f"{self.target} already holds results ({listed(present)}): choose another --out "
                              "or add --overwrite")
        folders = [n for n in present if (self.target / n).is_dir() and not (self.target / n).is_symlink()]
        if folders:
            raise OutputError(f"{self.target / folders[0]} is a folder where a result file goes: move it away or "
                              "choose another --out")
        self.lock = FolderLock(self.target)
        try:
            inside = self.target.is_dir()
            removed = remove_stale_staging(self.target if inside else self.target.parent,
                                           None if inside else self.target.name)
            if removed:
                self.lock.notices.append(f"removed {len(removed)} staging folder(s) left by runs that ended "
                                         f"without finishing ({listed(removed)})")
            for line in self.lock.notices:
                teller(progress)(f"{self.target}: {line}")
            self.staging = self._make_staging(inside)
        except BaseException:
            self.lock.release()
            raise

    def _make_staging(self, inside: bool) -> Path:
        parent = self.target if inside else self.target.parent
        try:
            parent.mkdir(parents=True, exist_ok=True)
            return Path(tempfile.mkdtemp(prefix=staging_prefix(None if inside else self.target.name), dir=parent))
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
            self._move_in()
            self.discard()
        self.lock.release()
        return [self.target / n for n in self.names]

    def _move_in(self) -> None:
        """Move the staged files over the old ones, the manifest last; on a failure put the old ones back."""
        previous = self.staging / ".previous"
        previous.mkdir()
        moved_aside, moved_in = [], []
        try:
            for name in dict.fromkeys(self.names + self.stale):
                if _exists(self.target / name) and not (self.target / name).is_dir():
                    os.replace(self.target / name, previous / name)
                    moved_aside.append(name)
            for name in sorted(self.names, key=lambda n: n == self.manifest):
                os.replace(self.staging / name, self.target / name)
                moved_in.append(name)
        except OSError:
            for name in moved_in:
                with contextlib.suppress(OSError):
                    os.unlink(self.target / name)
            for name in moved_aside:
                with contextlib.suppress(OSError):
                    os.replace(previous / name, self.target / name)
            raise

    def discard(self) -> None:
        """Remove the staging folder and give up the lock (after a failure: the target is left as it was)."""
        if self.staging is not None:
            shutil.rmtree(self.staging, ignore_errors=True)
        self.lock.release()

    def __enter__(self) -> "OutputFolder":
        return self

    def __exit__(self, kind, error, trace) -> None:
        """Discard what was not committed (on any failure, Ctrl-C included); a file error names the final
        path, not the staged one."""
        self.discard()
        if error is None:
            return
        if isinstance(error, OSError) and error.filename and str(error.filename).startswith(str(self.staging)):
            error.filename = str(self.target / Path(error.filename).relative_to(self.staging))

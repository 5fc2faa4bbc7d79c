"""One run at a time per output folder, and what dead runs left behind.

A run holds a lock file (created exclusively, naming its process) for as long as it writes a folder; a
second run into the same folder is refused while the first is alive. A lock or staging folder whose
process has ended (killed, out of memory, power cut) is stale: the next run removes it and says so.
Staging folders carry their process number in their name (``.rvparc-staging-<pid>-...``) for that.

Locks are re-entrant within one process (batch holds its cohort folder and writes its tables into it).
"""
from __future__ import annotations

import contextlib
import json
import os
import re
import shutil
import socket
import sys
import time
from pathlib import Path

from ..errors import OutputError

STAGING_PREFIX = ".rvparc-staging-"
"""Hidden folders results are written into before they are moved into place."""
LOCK_NAME = ".rvparc-lock"
"""The lock file inside an existing output folder (``.<name>.rvparc-lock`` beside a folder not made yet)."""
_UNREADABLE_GRACE_S = 10.0
"""A lock file that cannot be read yet (its run is writing it) counts as held for this long."""
_HELD: dict[Path, int] = {}
"""Locks this process holds: path -> how many holders."""


def process_alive(pid: int) -> bool:
    """Whether process ``pid`` runs on this machine (a process of another user counts as running)."""
    if pid == os.getpid():
        return True
    if pid <= 0:
        return False
    if sys.platform == "win32":  # os.kill(pid, 0) would end the process on Windows
        import ctypes

        kernel = ctypes.windll.kernel32
        handle = kernel.OpenProcess(0x1000, False, pid)  # PROCESS_QUERY_LIMITED_INFORMATION
        if not handle:
            return False
        code = ctypes.c_ulong()
        kernel.GetExitCodeProcess(handle, ctypes.byref(code))
        kernel.CloseHandle(handle)
        return code.value == 259  # STILL_ACTIVE
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    except PermissionError:
        return True
    return True


def lock_path(target: Path) -> Path:
    """Where the lock of output folder ``target`` lives: inside it once it exists, else beside it."""
    return target / LOCK_NAME if target.is_dir() else target.parent / f".{target.name}{LOCK_NAME}"


def _holder(path: Path) -> dict | None:
    """The lock's record, {} if it is being written, None if it is stale or gone."""
    try:
        record = json.loads(path.read_text(encoding="utf-8"))
        pid, host = int(record["pid"]), str(record["host"])
    except FileNotFoundError:
        return None
    except (OSError, ValueError, KeyError, TypeError):
        with contextlib.suppress(OSError):
            if time.time() - path.lstat().st_mtime < _UNREADABLE_GRACE_S:
                return {}
        return None
    if host != socket.gethostname():
        return record  # another machine's run: only its owner can tell it ended
    return record if process_alive(pid) else None


class FolderLock:
    """Hold ``lock_path(target)`` for a run (a context manager); :attr:`notices` says what was cleaned.

    Raises
    ------
    OutputError
        Another live run holds the folder, or the lock cannot be written.
    """

    def __init__(self, target):
        self.target = Path(target)
        self.notices: list[str] = []
        self.paths = [p for p in dict.fromkeys([lock_path(self.target), self.target.parent /
                                                f".{self.target.name}{LOCK_NAME}"])]
        self.path = self.paths[0]
        self._key = self.path.resolve()
        self._held = True
        if _HELD.get(self._key):
            _HELD[self._key] += 1
            return
        for path in self.paths:  # a run that began before the folder existed locks beside it
            if path.resolve() in _HELD:
                continue
            self._check(path)
        self._create()
        _HELD[self._key] = 1

    def _check(self, path: Path) -> None:
        if not os.path.lexists(path):
            return
        holder = _holder(path)
        if holder is not None:
            who = f"process {holder['pid']} on {holder['host']}" if holder else "a run starting now"
            raise OutputError(f"another rvparc run ({who}) is writing {self.target}: wait for it to end or choose "
                              f"another --out (if no run is alive, remove {path})")
        with contextlib.suppress(FileNotFoundError):
            os.unlink(path)
        self.notices.append(f"removed the lock of a run that ended without finishing ({path.name})")

    def _create(self) -> None:
        record = {"pid": os.getpid(), "host": socket.gethostname(), "started": time.strftime("%Y-%m-%dT%H:%M:%S"),
                  "command": " ".join(sys.argv)}
        try:
            self.path.parent.mkdir(parents=True, exist_ok=True)
            handle = os.open(self.path, os.O_WRONLY | os.O_CREAT | os.O_EXCL, 0o644)
        except FileExistsError:
            if not self.path.parent.is_dir():
                raise OutputError(f"cannot write results to {self.target} ({self.path.parent} is a file): choose "
                                  "another --out") from None
            raise OutputError(f"another rvparc run began writing {self.target} just now: wait for it to end or "
                              "choose another --out") from None
        except OSError as error:
            raise OutputError(f"cannot write results to {self.target} ({error.strerror or error}): choose "
                              "another --out") from None
        with os.fdopen(handle, "w", encoding="utf-8") as file:
            json.dump(record, file)

    def release(self) -> None:
        """Give the lock up, once (the last holder in this process removes the file)."""
        if not self._held:
            return
        self._held = False
        count = _HELD.get(self._key, 0)
        if count > 1:
            _HELD[self._key] = count - 1
            return
        _HELD.pop(self._key, None)
        with contextlib.suppress(OSError):
            os.unlink(self.path)

    def __enter__(self) -> FolderLock:
        return self

    def __exit__(self, *exc) -> None:
        self.release()


_STAGING_PID = re.compile(re.escape(STAGING_PREFIX) + r"(\d+)-")


def staging_prefix(target_name: str | None = None) -> str:
    """This process's staging prefix: inside the target, or beside it (``target_name`` given)."""
    return f"{STAGING_PREFIX}{os.getpid()}-" + (f"{target_name}-" if target_name else "")


def remove_stale_staging(folder: Path, target_name: str | None = None) -> list[str]:
    """Remove staging folders in ``folder`` of processes that ended; their names.

    Inside an output folder (``target_name`` None; the caller holds its lock) every staging folder but
    this process's is stale, including those of older versions without a process number. Beside one,
    only those of ``target_name`` whose process ended.
    """
    removed = []
    try:
        entries = list(os.scandir(folder))
    except OSError:
        return removed
    for entry in entries:
        if not entry.name.startswith(STAGING_PREFIX) or not entry.is_dir(follow_symlinks=False):
            continue
        match = _STAGING_PID.match(entry.name)
        pid = int(match.group(1)) if match else None
        if target_name is not None and (pid is None or not entry.name[match.end():].startswith(f"{target_name}-")):
            continue
        if pid == os.getpid() or (pid is not None and process_alive(pid)):
            continue
        shutil.rmtree(entry.path, ignore_errors=True)
        removed.append(entry.name)
    return removed


def sweep(folder: Path) -> list[str]:
    """Remove the staging folders and locks of dead runs in ``folder`` (the caller holds what contains it).

    Returns
    -------
    list of str
        The names removed.
    """
    removed = remove_stale_staging(folder)
    try:
        locks = [e for e in os.scandir(folder) if e.name.endswith(LOCK_NAME) and e.is_file(follow_symlinks=False)]
    except OSError:
        return removed
    for entry in locks:
        if Path(entry.path).resolve() not in _HELD and _holder(Path(entry.path)) is None:
            with contextlib.suppress(OSError):
                os.unlink(entry.path)
            removed.append(entry.name)
    return removed

"""Which processes are alive, read from Linux's /proc (the tests that check that nothing is left running)."""
from __future__ import annotations

from pathlib import Path

STAT_FIELDS = {"parent": 1, "session": 3}
"""Fields of /proc/<pid>/stat after the command's name: 1 the parent's pid, 3 the session."""


def live_processes(field: str, value: int) -> list[int]:
    """The pids of the processes alive (not zombies) whose ``field`` ('parent' or 'session') is ``value``."""
    alive = []
    for stat in Path("/proc").glob("[0-9]*/stat"):
        try:
            fields = stat.read_text().rsplit(")", 1)[1].split()
        except OSError:
            continue
        if int(fields[STAT_FIELDS[field]]) == value and fields[0] != "Z":
            alive.append(int(stat.parent.name))
    return alive

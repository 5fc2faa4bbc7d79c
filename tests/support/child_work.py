"""Work that :func:`rv_parcellation.core.workers.run_beside` hands to a child process in the tests (the child
imports it by name: the tests put this folder on PYTHONPATH)."""
from __future__ import annotations

import os


def die_unless_in(parent_pid: int) -> str:
    """End the process at once (as the out-of-memory killer would) unless it is ``parent_pid``."""
    if os.getpid() != parent_pid:
        os._exit(9)
    return f"ran in {parent_pid}"

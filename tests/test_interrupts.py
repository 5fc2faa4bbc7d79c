"""Ctrl-C and SIGTERM: "interrupted", exit 130, the old results left, no staging, no process left behind."""
from __future__ import annotations

import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest
from support.processes import live_processes
from support.shapes import write_phantom_pair

from rv_parcellation.core.cli import main
from rv_parcellation.core.inputs.phantom import make_phantom

pytestmark = pytest.mark.skipif(sys.platform == "win32", reason="POSIX signals")


@pytest.fixture(scope="module")
def pair(tmp_path_factory):
    folder = tmp_path_factory.mktemp("pair")
    return write_phantom_pair(folder, make_phantom(resolution=48))  # about 4 s a pair: time to interrupt it


def _as_from_a_terminal():
    """In the child: Ctrl-C and SIGTERM at their defaults, as a terminal starts a command (a child inherits
    an ignored signal, and the command rightly leaves an ignored SIGINT ignored: a background job)."""
    signal.signal(signal.SIGINT, signal.SIG_DFL)
    signal.signal(signal.SIGTERM, signal.SIG_DFL)


def _start(args, **options):
    return subprocess.Popen([sys.executable, "-m", "rv_parcellation.core.cli", *map(str, args)],
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True,
                            preexec_fn=_as_from_a_terminal, **options)


def _ignored_here(kind) -> bool:
    """Whether this process ignores ``kind`` at the C level (Linux /proc; False elsewhere)."""
    status = Path("/proc/self/status")
    if not status.exists():
        return False
    mask = next(int(line.split()[1], 16) for line in status.read_text().splitlines() if line.startswith("SigIgn"))
    return bool(mask >> (int(kind) - 1) & 1)


def _wait_for(predicate, seconds=120.0):
    deadline = time.time() + seconds
    while not predicate():
        assert time.time() < deadline, "timed out"
        time.sleep(0.05)


def _staging(folder: Path) -> list[Path]:
    return [p for p in folder.rglob(".rvparc*")] if folder.exists() else []


def _session_processes(session: int) -> list[int]:
    """Processes still alive in a session (Linux /proc)."""
    return live_processes("session", session)


@pytest.mark.parametrize("kind", [signal.SIGINT, signal.SIGTERM])
def test_an_interrupted_run_says_so_keeps_the_old_results_and_leaves_no_staging(pair, tmp_path, kind):
    ed, es, lm = pair
    out = tmp_path / "out"
    assert main(["parcellate", str(ed), "--landmarks", str(lm), "--out", str(out)]) == 0
    before = {p.name: p.read_bytes() for p in out.iterdir()}
    ignored = signal.getsignal(signal.SIGINT) is signal.SIG_IGN or _ignored_here(signal.SIGINT)
    process = _start(["parcellate", ed, es, "--landmarks", lm, "--out", out, "--overwrite"])
    _wait_for(lambda: any(p.name.startswith(".rvparc-staging-") for p in out.iterdir()))
    time.sleep(1.0)  # into the work (a pair takes about 4 s here)
    process.send_signal(kind)
    _, err = process.communicate(timeout=120)
    assert process.returncode == 130, f"(SIGINT ignored in the test's process: {ignored})\n{err}"
    assert err.strip().splitlines()[-1] == "rvparc: interrupted"
    assert {p.name: p.read_bytes() for p in out.iterdir()} == before  # no staging, no lock, nothing new


@pytest.mark.skipif(not sys.platform.startswith("linux"), reason="reads /proc")
def test_ctrl_c_stops_a_parallel_batch_and_its_workers(pair, tmp_path):
    ed, es, lm = pair
    rows = [f"s{k},{ed};{es},{lm},," for k in range(4)]
    manifest = tmp_path / "manifest.csv"
    manifest.write_text("subject,input,landmarks,ed,es\n" + "\n".join(rows) + "\n")
    out = tmp_path / "out"
    process = _start(["batch", manifest, "--out", out, "-j", "2"], start_new_session=True)
    _wait_for(lambda: len([p for p in _staging(out / "subjects") if p.name.startswith(".rvparc-staging")]) >= 2)
    time.sleep(1.0)
    os.killpg(process.pid, signal.SIGINT)  # as a terminal does: to every process of the group
    _, err = process.communicate(timeout=120)
    assert process.returncode == 130, err
    assert err.strip().splitlines()[-1] == "rvparc: interrupted"
    assert not _staging(out)
    _wait_for(lambda: not _session_processes(process.pid), seconds=10)  # workers and fork server gone

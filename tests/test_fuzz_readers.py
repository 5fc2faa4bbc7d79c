"""Fuzz the mesh readers with the engine of tools/fuzz_readers.py: about 3000 seeded mutations of small valid
files of every format, read in one worker process under a 2 GiB memory cap and a 15 s alarm per file. Any
exception other than the project's one-line error, a hang or a blow-up fails the test, with the format, seed,
index and mutations that reproduce it (``python tools/fuzz_readers.py --replay FORMAT:SEED:INDEX``)."""
import importlib.util
import sys
from pathlib import Path

import pytest

TOOL = Path(__file__).resolve().parents[1] / "tools" / "fuzz_readers.py"
COUNT, SEED = 3000, 20240601


def _engine():
    """tools/fuzz_readers.py as a module (tools/ is not a package)."""
    spec = importlib.util.spec_from_file_location("fuzz_readers", TOOL)
    module = importlib.util.module_from_spec(spec)
    sys.modules[spec.name] = module  # dataclasses look their module up while the file runs
    spec.loader.exec_module(module)
    return module


fuzz = _engine()


@pytest.mark.parametrize("fmt", list(fuzz.FORMATS))
def test_seed_files_read(tmp_path, fmt):
    """The mutations start from files that read: otherwise the fuzzing would only exercise refusals."""
    suffix, seeds = fuzz.FORMATS[fmt]
    for k, data in enumerate(seeds()):
        path = tmp_path / f"seed{k}{suffix}"
        path.write_bytes(data)
        assert fuzz.read_one(fmt, path, fuzz.HANG_SECONDS)["status"] == "ok", (fmt, k)


def test_mutations_are_reproducible():
    for fmt, (_, seeds) in fuzz.FORMATS.items():
        files = seeds()
        if fmt == "tomtec_zip":  # zip bombs take a moment to build: compare the mutations without them
            continue
        first = [fuzz.mutate(fmt, files, fuzz.file_rng(7, fmt, i)) for i in range(20)]
        assert first == [fuzz.mutate(fmt, files, fuzz.file_rng(7, fmt, i)) for i in range(20)]


def test_an_offender_is_reported(tmp_path, monkeypatch):
    """The worker's verdicts: a foreign exception is an offender (with its traceback), the project's error is
    a refusal, a refusal of many lines is an offender."""
    from rv_parcellation.core import io
    from rv_parcellation.core.errors import MeshFileError
    path = tmp_path / "x.obj"
    path.write_text("v 0 0 0\n")
    for raised, status in [(IndexError("boom"), "offender"), (MeshFileError("x.obj", "bad"), "refused"),
                           (MeshFileError("x.obj", "a\nb"), "offender"), (MemoryError(), "offender")]:
        def reader(_, raised=raised):
            raise raised
        monkeypatch.setattr(io, "read_mesh", reader)
        result = fuzz.read_one("obj", path, fuzz.HANG_SECONDS)
        assert result["status"] == status, (raised, result)
        if isinstance(raised, IndexError):
            assert result["error"] == "IndexError: boom" and "raise raised" in result["traceback"]


def test_fuzz_readers(tmp_path):
    summary = fuzz.run(COUNT, SEED, tmp_path)
    print()
    print(summary.report())
    assert summary.files == COUNT
    assert not summary.offenders, summary.report()
    assert all(s.ok and s.refused for s in summary.stats.values()), "every format both reads and refuses"
    assert summary.peak_rss < fuzz.MEMORY_CAP


def test_a_file_identical_to_an_earlier_one_gets_its_verdict_without_a_reading(tmp_path, monkeypatch):
    """Mutations recur byte for byte (each zip bomb is built once; short files recur): each distinct file is read
    once, and a repeat gets the verdict that reading it again gives."""
    import hashlib
    import signal

    reads = []
    read_one = fuzz.read_one
    monkeypatch.setattr(fuzz, "read_one", lambda fmt, path, hang: reads.append((fmt, path.read_bytes())) or
                        read_one(fmt, path, hang))
    counts = {"stl_ascii": 300, "ply_binary": 300}  # quick formats with repeats among their first 300
    records = []
    alarm = signal.getsignal(signal.SIGALRM)
    fuzz.worker({"counts": counts, "seed": SEED, "folder": str(tmp_path), "hang": fuzz.HANG_SECONDS,
                 "memory": None}, records.append)  # no cap on this process's address space
    assert signal.getsignal(signal.SIGALRM) == alarm
    files = {(r["format"], r["index"]): r for r in records if "format" in r}
    made = {key: fuzz.mutate(key[0], fuzz.FORMATS[key[0]][1](), fuzz.file_rng(SEED, *key))[0] for key in files}
    distinct = {(fmt, hashlib.sha256(data).digest()) for (fmt, _), data in made.items()}
    assert len(files) == sum(counts.values()) and len(reads) == len(distinct) < len(files)
    checked = set()
    for key in (k for k, r in files.items() if r.get("repeat")):
        if made[key] not in checked:
            checked.add(made[key])
            path = tmp_path / f"again{fuzz.FORMATS[key[0]][0]}"
            path.write_bytes(made[key])
            assert read_one(key[0], path, fuzz.HANG_SECONDS)["status"] == files[key]["status"], key
    assert checked

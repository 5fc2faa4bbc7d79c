"""The extension on every supported Blender Python, and what enabling it imports.

Blender 4.2-5.0 run CPython 3.11 (the normal test run: bpy 5.0.1), Blender 5.1 and later CPython 3.13.
:func:`test_blender_tests_pass_under_bpy_5_2_on_python_3_13` runs the Blender test files again under
bpy 5.2.3 on Python 3.13, in a virtual environment built once from PyPI and cached under
``~/.cache/rv_parcellation/`` (``RV_PARCELLATION_CACHE`` overrides it): bpy 5.2.3 and numpy 2.3 (what
Blender 5.1 ships; pyproject's extra ``blender-py313``), the manifest's cp313 wheels (the very files the
py313 zip bundles), the package's other dependencies and pytest, with this checkout on its path. It
skips where no Python 3.13 exists (``RV_PARCELLATION_PYTHON313`` names one; else ``python3.13`` on PATH
or pyenv's).
By default it runs :data:`UNDER_313` there (each operator's main flow and what Blender's API could change);
``RV_PARCELLATION_PY313_SCOPE=all`` runs every Blender test file, ``=essential`` only :data:`MUST_PASS`.
"""
from __future__ import annotations

import hashlib
import importlib.util
import json
import os
import re
import shutil
import subprocess
import sys
import tempfile
import time
import tomllib
import xml.etree.ElementTree as ET
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
PYPROJECT = tomllib.loads((ROOT / "pyproject.toml").read_text(encoding="utf-8"))["project"]
# bpy 5.2.3 (Blender 5.2 LTS as a module; Python 3.13 only) and numpy 2.3 (what Blender 5.1 ships;
# bpy 5.2.3 asks for >= 2.2, < 3): the extra blender-py313 of pyproject.toml.
BLENDER_313 = PYPROJECT["optional-dependencies"]["blender-py313"]
SHARED_DATA_SKIP = "shared test data not found"  # conftest's skip where ../shared is absent (a fresh clone)
CHILD = "RV_PARCELLATION_IN_VERSIONS_VENV"  # set in the inner run, so that it does not start another
# Must pass (not skip) under 3.13 as well: enable, Parcellate, the built py313 zip, enabling imports.
MUST_PASS = (
    "test_blender.py::test_extension_enables_from_the_source_folder",
    "test_blender.py::test_parcellate_adds_region_objects_and_stores_core_volumes[sphere]",
    "test_blender.py::test_disable_unregisters_every_class",
    "test_blender.py::test_manifest_wheels_cover_every_platform_without_numpy",
    "test_blender.py::test_built_zip_validates_and_installs_with_its_wheels",
    "test_blender_versions.py::test_enabling_imports_no_numerics_and_registers_every_module",
)
# Run under 3.13 by default besides MUST_PASS: each operator's main flow once, and what Blender's API could
# change between versions (Mesh.validate's manifold checks, modal timers, the render, file handlers,
# shape keys, attributes, the command line); about a third of the Blender tests' time. Every Blender test
# file runs there with RV_PARCELLATION_PY313_SCOPE=all (before a release, or after a change in rv_addon/).
UNDER_313 = MUST_PASS + (
    "test_blender.py::test_region_objects_are_manifold_without_slivers_by_bmeshs_checks",
    "test_blender_background.py::test_cycle_run_modal_gives_the_numbers_of_core_and_tells_a_line_per_frame",
    "test_blender_cli.py::test_the_blender_command_writes_what_rvparc_parcellate_writes",
    "test_blender_cycle.py::test_cycle_of_the_tomtec_beat_equals_core_on_the_same_frames",
    "test_blender_import.py::test_a_tomtec_obj_export_imports_with_its_times_and_tomtecs_ed_and_es",
    "test_blender_import.py::test_file_menu_entry_and_file_handler_are_registered_and_removed_on_disable",
    "test_blender_remodel.py::test_remodel_adds_a_key_whose_volume_rises_by_the_target[global_scaling]",
    "test_blender_render.py::test_a_workbench_render_after_parcellate_shows_every_region_the_same_twice_and_at_es",
    "test_blender_report.py::test_report_writes_the_command_lines_tables_and_a_figure_with_every_colour",
    "test_blender_strain.py::test_strain_attributes_are_cores_per_face_strain",
    "test_blender_surface.py::test_distance_maps_are_cores_surface_distances_with_the_nearest_region_as_active_colours",
    "test_blender_surface.py::test_operators_are_undoable_and_unregister_with_their_panels",
)


def _load(path: Path, name: str):
    spec = importlib.util.spec_from_file_location(name, path)
    module = importlib.util.module_from_spec(spec)
    sys.modules[name] = module  # dataclasses look their module up there
    spec.loader.exec_module(module)
    return module


# --- enabling stays light ---------------------------------------------------------------------------

def test_enabling_imports_no_numerics_and_registers_every_module():
    if importlib.util.find_spec("bpy") is None:
        pytest.skip("bpy (Blender as a Python module) is not installed")
    bench = _load(ROOT / "benchmarks" / "bench_blender_enable.py", "bench_blender_enable")
    # A fresh interpreter: this process may have imported scipy & co. already.
    figures = bench.measure(repeats=1)
    assert figures["result"] == ["FINISHED"] and figures["enabled"], figures
    assert Path(figures["addon_file"]).resolve() == (ROOT / "__init__.py").resolve()
    new = figures["new_modules"]
    assert bench.heavy_imports(new) == [], "enabling the extension imported numerics; import them in execute()"
    # the names the UI lists come from small modules: the clipping (numpy's machinery) and the remodelling
    # cases (their dataclasses and file reading) were imported for a tuple of names each
    for machinery in ("core.parcellation.clipping", "core.remodelling.cases", "core.mesh.topology"):
        assert f"{bench.ADDON_MODULE}.{machinery}" not in new, machinery
    # The check covers every UI module rv_addon registers (whatever MODULES lists now).
    ui_modules = figures["ui_modules"]
    source = (ROOT / "rv_addon" / "__init__.py").read_text(encoding="utf-8")
    assert ui_modules and all(f'"{name}"' in source for name in ui_modules)
    for name in ui_modules:
        assert f"{bench.ADDON_MODULE}.rv_addon.{name}" in new, f"rv_addon.{name} was not imported by enabling"
    assert figures["registered"]["operator"] and figures["registered"]["panel"]
    assert "parcellate" in figures["registered"]["operators"]
    assert len(figures["warm_s"]) == 1  # disable and enable again work in the fresh process too


# --- bpy 5.2.3 on Python 3.13 -----------------------------------------------------------------------

def _python313() -> str | None:
    candidates = [os.environ.get("RV_PARCELLATION_PYTHON313"), shutil.which("python3.13")]
    pyenv = Path(os.environ.get("PYENV_ROOT", Path.home() / ".pyenv")) / "versions"
    candidates += [str(p / "bin" / "python") for p in sorted(pyenv.glob("3.13*"), reverse=True)]
    for candidate in filter(None, candidates):
        try:
            run = subprocess.run([candidate, "-c", "import sys, venv; print(sys.version_info[:2] == (3, 13))"],
                                 capture_output=True, text=True, timeout=60)
        except OSError:
            continue
        if run.stdout.strip() == "True":
            return candidate
    return None


def _requirements(tool) -> list[str]:
    """What the 3.13 environment installs: bpy, Blender's numpy, the py313 zip's wheels, the other dependencies."""
    manifest = tool.read_manifest()
    wheels = tool.wheels_for(manifest, tool.this_platform(), "3.13")
    bundled = {w.name.lower() for w in wheels}
    others = [d for d in PYPROJECT["dependencies"]
              if re.split(r"[<>=!~\[; ]", d, maxsplit=1)[0].lower() not in bundled | {"numpy"}]
    return [*BLENDER_313, *(f"{w.name}=={w.version}" for w in wheels), *others, "pytest>=7"]


def _environment(python: str, requirements: list[str], package_index) -> tuple[Path, float | None]:
    """The cached virtual environment (built if missing) and the seconds its build took (None: cached)."""
    cache = Path(os.environ.get("RV_PARCELLATION_CACHE", Path.home() / ".cache" / "rv_parcellation"))
    key = hashlib.sha256(json.dumps([python, requirements]).encode()).hexdigest()[:12]
    bpy = next(r for r in requirements if r.startswith("bpy")).replace("==", "")
    venv = cache / f"venv-py313-{bpy}-{key}"
    marker = venv / "rv_parcellation_requirements.json"
    if not marker.is_file():
        package_index()  # skips when PyPI cannot be reached
        cache.mkdir(parents=True, exist_ok=True)
        start = time.perf_counter()
        staging = Path(tempfile.mkdtemp(prefix=venv.name + ".", dir=cache))
        try:
            subprocess.run([python, "-m", "venv", str(staging)], check=True, capture_output=True, timeout=300)
            wheel_dir = ROOT / "wheels"  # the build tool's download cache: the very files the zip bundles
            pip = [str(staging / "bin" / "python"), "-m", "pip", "install", "-q", "--only-binary=:all:"]
            run = subprocess.run(pip + (["--find-links", str(wheel_dir)] if wheel_dir.is_dir() else []) + requirements,
                                 capture_output=True, text=True, timeout=1800)
            assert run.returncode == 0, f"pip install failed:\n{run.stdout[-3000:]}\n{run.stderr[-3000:]}"
            (staging / "rv_parcellation_requirements.json").write_text(json.dumps(requirements, indent=1))
            if not marker.is_file():  # else another run finished one meanwhile: use that
                if venv.exists():  # an unfinished one
                    shutil.rmtree(venv)
                staging.rename(venv)
        finally:
            shutil.rmtree(staging, ignore_errors=True)
        built = time.perf_counter() - start
    else:
        built = None
    # This checkout as the package rv_parcellation (the repository root is the package), re-pointed on
    # every run so that the cached environment follows the checkout without writing into it.
    link_dir = venv / "rv_parcellation_src"
    link_dir.mkdir(exist_ok=True)
    link = link_dir / "rv_parcellation"
    if link.is_symlink() or link.exists():
        link.unlink()
    link.symlink_to(ROOT, target_is_directory=True)
    (next((venv / "lib").glob("python3.13/site-packages")) / "rv_parcellation_checkout.pth").write_text(
        str(link_dir) + "\n")
    return venv, built


@pytest.mark.network
def test_blender_tests_pass_under_bpy_5_2_on_python_3_13(tmp_path, package_index):
    if os.environ.get(CHILD):
        pytest.skip("this is the run inside the Python 3.13 environment")
    python = _python313()
    if python is None:
        pytest.skip("no Python 3.13 here (set RV_PARCELLATION_PYTHON313, or put python3.13 on PATH)")
    tool = _load(ROOT / "tools" / "build_extension.py", "build_extension")
    if tool.this_platform() not in tool.read_manifest()["platforms"]:
        pytest.skip(f"this machine ({tool.this_platform()}) is not a supported extension platform")
    requirements = _requirements(tool)
    venv, built = _environment(python, requirements, package_index)
    venv_python = venv / "bin" / "python"

    check = subprocess.run([str(venv_python), "-c", """
import json, sys, numpy, scipy, pygeodesic, pytetwild, rv_parcellation
print(json.dumps({"python": sys.version.split()[0], "numpy": numpy.__version__, "scipy": scipy.__version__,
                  "rv_parcellation": rv_parcellation.__file__}))
"""], capture_output=True, text=True, timeout=300, cwd=tmp_path)
    assert check.returncode == 0, check.stderr
    versions = json.loads(check.stdout.strip().splitlines()[-1])
    assert versions["python"].startswith("3.13.") and versions["numpy"].startswith("2.3.")
    assert f"scipy=={versions['scipy']}" in requirements  # the py313 zip's scipy
    assert Path(versions["rv_parcellation"]).resolve() == (ROOT / "__init__.py").resolve()

    # UNDER_313; with RV_PARCELLATION_PY313_SCOPE=all every Blender test file (this one included: its enable
    # check runs there too), with =essential only MUST_PASS.
    scope = os.environ.get("RV_PARCELLATION_PY313_SCOPE", "")
    if scope == "all":
        selection = sorted(str(p) for p in (ROOT / "tests").glob("test_blender*.py"))
    else:
        selection = [str(ROOT / "tests" / name) for name in (MUST_PASS if scope == "essential" else UNDER_313)]
    report = tmp_path / "junit.xml"
    env = {k: v for k, v in os.environ.items() if k not in ("PYTHONPATH", "PYTEST_ADDOPTS")}
    env[CHILD] = "1"
    start = time.perf_counter()
    run = subprocess.run([str(venv_python), "-m", "pytest", "-q", "-p", "no:cacheprovider", "-rfEs", "--durations=5",
                          f"--basetemp={tmp_path / 'inner'}", f"--junitxml={report}", *selection],
                         capture_output=True, text=True, env=env, cwd=ROOT, timeout=1800)
    seconds = time.perf_counter() - start
    print(f"Python 3.13 environment: {'built in %.0f s' % built if built is not None else 'cached'} ({venv}); "
          f"Blender tests under bpy 5.2.3: {seconds:.0f} s")
    print(run.stdout[run.stdout.rfind("slowest"):] if "slowest" in run.stdout else run.stdout[-2000:])
    assert report.is_file(), run.stdout[-3000:] + run.stderr[-3000:]
    outcomes, problems = {}, []
    for case in ET.parse(report).getroot().iter("testcase"):
        name = f"{case.get('classname').rsplit('.', 1)[-1]}.py::{case.get('name')}"
        outcome = next((child for child in case if child.tag in ("failure", "error", "skipped")), None)
        outcomes[name] = "passed" if outcome is None else outcome.tag
        if outcome is not None and outcome.tag == "skipped" and SHARED_DATA_SKIP in (outcome.get("message") or ""):
            outcomes[name] = "skipped: no ../shared"
        if outcome is not None and outcome.tag != "skipped":
            problems.append(f"{name}: {outcome.tag}: {(outcome.get('message') or '')[:300]}\n"
                            f"{(outcome.text or '')[-1500:]}")
    assert run.returncode == 0 and not problems, "under bpy 5.2.3 on Python 3.13:\n" + "\n\n".join(problems) + (
        "" if problems else run.stdout[-3000:] + run.stderr[-3000:])
    for name in MUST_PASS:
        assert outcomes.get(name) == "passed", (name, outcomes.get(name))
    for name in UNDER_313 if scope not in ("all", "essential") else ():  # chosen to run: they skip only for
        assert outcomes.get(name) in ("passed", "skipped: no ../shared"), (name, outcomes.get(name))  # the data


def test_the_tests_chosen_for_python_3_13_exist():
    """A renamed Blender test would drop out of the 3.13 run; this says so wherever the run is skipped."""
    assert len(set(UNDER_313)) == len(UNDER_313)
    assert SHARED_DATA_SKIP in (ROOT / "tests" / "conftest.py").read_text(encoding="utf-8")  # the skip it allows
    for node in UNDER_313:
        file, name = node.split("::")
        source = (ROOT / "tests" / file).read_text(encoding="utf-8")
        assert re.search(rf"^def {re.escape(name.split('[')[0])}\(", source, re.MULTILINE), node

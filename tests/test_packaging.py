"""One import name in both worlds: core runs without Blender; the package ships its presets."""
import pkgutil
import re
import subprocess
import sys
from pathlib import Path

import rv_parcellation
import rv_parcellation.core

ROOT = Path(__file__).resolve().parents[1]


def test_core_never_imports_bpy():
    offenders = [str(p.relative_to(ROOT)) for p in (ROOT / "core").rglob("*.py")
                 if re.search(r"^\s*(import bpy|from bpy)", p.read_text(), re.MULTILINE)]
    assert offenders == []


def test_every_core_module_imports_with_bpy_unavailable():
    modules = [m.name for m in pkgutil.walk_packages(rv_parcellation.core.__path__, "rv_parcellation.core.")]
    assert "rv_parcellation.core.parcellation.single_frame" in modules and "rv_parcellation.core.cli" in modules
    code = "import sys; sys.modules['bpy'] = None\n" + "".join(f"import {m}\n" for m in modules)
    done = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True)
    assert done.returncode == 0, done.stderr


def test_package_uses_relative_imports_only():
    """Inside Blender the package is bl_ext.<repo>.rv_parcellation: absolute self-imports would break."""
    sources = [p for p in ROOT.rglob("*.py") if p.parts[len(ROOT.parts)] in ("core", "rv_addon") or p.parent == ROOT]
    offenders = [str(p.relative_to(ROOT)) for p in sources
                 if re.search(r"^\s*(from|import) rv_parcellation\b", p.read_text(), re.MULTILINE)]
    assert offenders == []


def test_installed_package_maps_to_this_checkout_and_ships_presets():
    assert Path(rv_parcellation.__file__).resolve().parent == ROOT
    from rv_parcellation.core.landmarks import available_presets

    assert "tomtec_rv_938" in available_presets()


def test_console_command_runs():
    done = subprocess.run([sys.executable, "-m", "rv_parcellation.core.cli", "--help"], capture_output=True, text=True)
    assert done.returncode == 0 and "parcellate" in done.stdout and "demo" in done.stdout


def test_the_help_of_every_command_loads_no_numpy():
    """``rvparc --help`` took 0.30 s, half of it importing numpy for one default; it loads none of it now."""
    code = ("import sys\nfrom rv_parcellation.core.cli import _parser\n"
            "parser = _parser()\nassert 'numpy' not in sys.modules, sorted(m for m in sys.modules if 'numpy' in m)\n")
    done = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True)
    assert done.returncode == 0, done.stderr


def test_public_names_resolve_and_load_lazily():
    code = ("import sys, rv_parcellation.core as core, rv_parcellation.core.parcellation.clipping\n"
            "assert 'scipy' not in sys.modules, 'importing one step loaded scipy'\n"
            "missing = [n for n in core.__all__ if getattr(core, n, None) is None]\n"
            "assert not missing, missing\n")
    done = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True)
    assert done.returncode == 0, done.stderr


def test_ci_runs_the_readme_test_command():
    readme = (ROOT / "README.md").read_text(encoding="utf-8")
    command = next(line.split("#")[0].strip() for line in readme.splitlines() if "pytest" in line and "pip" in line)
    lines = (ROOT / ".ci" / "run").read_text().splitlines()
    ci = [line for line in lines if line and not line.startswith(("#", "set", "cd"))]
    assert ci == [command]


def _core_imports() -> dict[str, set[str]]:
    """Module-level relative imports between core modules (function-level imports are lazy and excluded)."""
    import ast

    graph = {}
    for path in (ROOT / "core").rglob("*.py"):
        module = ".".join(path.relative_to(ROOT).with_suffix("").parts).removesuffix(".__init__")
        package = module if path.name == "__init__.py" else module.rsplit(".", 1)[0]
        targets = set()
        for node in ast.parse(path.read_text()).body:
            if isinstance(node, ast.ImportFrom) and node.level:
                base = package.split(".")[: len(package.split(".")) - node.level + 1]
                target = ".".join(base + ([node.module] if node.module else []))
                targets.add(target)
        graph[module] = targets
    return graph


def test_core_modules_import_each_other_without_cycles():
    graph = _core_imports()
    state = {}

    def visit(module, trail):
        if state.get(module) == "done":
            return
        assert state.get(module) != "open", " -> ".join(trail + [module])
        state[module] = "open"
        for target in graph.get(module, ()):
            visit(target, trail + [module])
        state[module] = "done"

    for module in graph:
        visit(module, [])
    assert graph["core.landmarks"] == {"core.errors"}  # the landmarks type imports nothing else of ours
    assert graph["core.errors"] == set()


def test_one_version_everywhere():
    import tomllib

    pyproject = tomllib.loads((ROOT / "pyproject.toml").read_text())["project"]["version"]
    manifest = tomllib.loads((ROOT / "blender_manifest.toml").read_text())["version"]
    assert rv_parcellation.core.__version__ == pyproject == manifest


LAYERS = {"errors": -1, "progress": -1, "landmarks": 0, "frames": 0, "mesh": 1, "io": 2, "workers": 2,
          "parcellation": 3, "strain": 4, "reproducibility": 5, "remodelling": 6, "inputs": 7, "outputs": 8, "jobs": 9,
          "sidebar": 10, "cli": 11}
"""core's floors: a module imports only its own sub-package and lower floors (two sub-packages on one floor
not each other). The package's ``__init__`` (the public API, lazily) stands above them all."""


def _all_core_imports() -> list[tuple[str, str, int]]:
    """(importing module, imported module, line) for every relative import in core, lazy ones included."""
    import ast

    arrows = []
    for path in (ROOT / "core").rglob("*.py"):
        module = ".".join(path.relative_to(ROOT).with_suffix("").parts).removesuffix(".__init__")
        package = module if path.name == "__init__.py" else module.rsplit(".", 1)[0]
        for node in ast.walk(ast.parse(path.read_text())):
            if isinstance(node, ast.ImportFrom) and node.level:
                base = package.split(".")[: len(package.split(".")) - node.level + 1]
                if node.module:
                    arrows.append((module, ".".join(base + [node.module]), node.lineno))
                else:
                    arrows += [(module, ".".join(base + [a.name]), node.lineno) for a in node.names]
    return arrows


def _floor(module: str) -> tuple[str, int] | None:
    parts = module.split(".")
    if len(parts) < 2 or parts[1] not in LAYERS:
        return None  # the package itself (its __init__ and its __version__)
    return parts[1], LAYERS[parts[1]]


def test_core_is_built_in_floors_each_importing_only_lower_ones():
    upward = []
    for source, target, line in _all_core_imports():
        a, b = _floor(source), _floor(target)
        if a is None or b is None or a[0] == b[0]:
            continue
        if not b[1] < a[1]:
            upward.append(f"{source}:{line} imports {target}")
    assert not upward, "\n".join(upward)
    mesh = {t for s, t, _ in _all_core_imports() if s.startswith("core.mesh.") and not t.startswith("core.mesh")}
    assert mesh <= {"core.errors"}, mesh  # geometry with no anatomy


def test_tests_share_helpers_only_through_the_support_package():
    """No test module imports another test module or a helper outside ``tests/support``."""
    import ast

    tests = ROOT / "tests"
    local = {p.stem for p in tests.glob("*.py")} | {p.name for p in tests.iterdir() if p.is_dir()}
    offenders = []
    for path in tests.glob("*.py"):
        for node in ast.walk(ast.parse(path.read_text())):
            names = [a.name for a in node.names] if isinstance(node, ast.Import) else (
                [node.module] if isinstance(node, ast.ImportFrom) and node.module and not node.level else [])
            offenders += [f"{path.name}: {name}" for name in names
                          if name.split(".")[0] in local and name.split(".")[0] != "support"]
    assert offenders == []

"""How long enabling the extension takes, and what it imports (target: <= 50 ms, no numerics at enable).

    python benchmarks/bench_blender_enable.py [--processes 5] [--repeats 10]

Each of ``--processes`` fresh interpreters imports ``bpy`` (Blender as a module) with its user folders
in a temporary folder, links this checkout as the extension ``bl_ext.rv_bench.rv_parcellation`` and
enables it with ``bpy.ops.preferences.addon_enable`` as the Preferences do. The first enable of a
process is the one a user waits for (cold: the add-on's modules are imported and its classes
registered); then ``--repeats`` disable/enable cycles time a re-enable (warm: modules already imported,
so register only). Python's bytecode goes to a temporary folder: one process before them compiles the
sources (the first enable after installing), and the timed ones read it, as a user's Blender does from
its second session on (this machine sets PYTHONDONTWRITEBYTECODE, under which every enable compiled every
module: 70 ms of the 60-64 ms measured before was ``compile``).
Printed: the median cold and warm enable times, and the modules enabling imported.
Blender itself extracts the extension's wheels into its site-packages on every enable (and removes them
on disable); with the wheels downloaded into ./wheels/ (tools/build_extension.py) that takes most of the
time and is printed apart: the target is for the add-on's own share (its imports and register()).

:func:`measure` is also what tests/test_blender_versions.py uses to check that enabling imports none of
:data:`HEAVY` (a behaviour check; the timing is reported, not asserted there).
"""
from __future__ import annotations

import argparse
import json
import os
import statistics
import subprocess
import sys
import tempfile
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
REPO_MODULE = "rv_bench"
ADDON_MODULE = f"bl_ext.{REPO_MODULE}.rv_parcellation"
# Imported by the operators when they run, never by enabling the extension.
HEAVY = ("scipy", "pygeodesic", "pytetwild", "matplotlib", "pyvista", "tqdm", "dask", "skfem")

# Runs in a fresh interpreter: argv = [checkout, add-on module, repository module, repeats]; prints one JSON line.
WORKER = r"""
import json, os, sys, tempfile, time
from pathlib import Path

root, module, repo_module, repeats = Path(sys.argv[1]), sys.argv[2], sys.argv[3], int(sys.argv[4])
home = Path(tempfile.mkdtemp(prefix="rv_enable_bench_"))
for kind in ("RESOURCES", "CONFIG", "SCRIPTS", "EXTENSIONS", "DATAFILES"):
    os.environ[f"BLENDER_USER_{kind}"] = str(home / kind.lower())
import bpy

# the parent's repository folder if it gives one (the same source paths in every process, so that
# bytecode cached by one is found by the next), else one of this process
repo_dir = Path(os.environ.get("RV_BENCH_REPO_DIR") or home / "repo")
if not (repo_dir / "rv_parcellation").exists():
    repo_dir.mkdir(exist_ok=True)
    (repo_dir / "rv_parcellation").symlink_to(root, target_is_directory=True)
bpy.context.preferences.extensions.repos.new(name="rv bench", module=repo_module, custom_directory=str(repo_dir),
                                             source="USER")
# Blender extracts the extension's wheels (those under wheels/ of the checkout, if downloaded) into its
# site-packages on every enable: timed apart, as Blender's work, not the add-on's.
from _bpy_internal.extensions import wheel_manager
wheel_times = []
apply_action = wheel_manager.apply_action
def timed_apply_action(*args, **kwargs):
    start = time.perf_counter()
    try:
        return apply_action(*args, **kwargs)
    finally:
        wheel_times.append(time.perf_counter() - start)
wheel_manager.apply_action = timed_apply_action

def enable():
    del wheel_times[:]
    start = time.perf_counter()
    result = bpy.ops.preferences.addon_enable(module=module)
    return result, time.perf_counter() - start, sum(wheel_times)

before = set(sys.modules)
result, cold, cold_wheels = enable()
new_modules = sorted(set(sys.modules) - before)
addon = sys.modules.get(module)
registered = {
    "operator": hasattr(bpy.types, "RV_PARCELLATION_OT_parcellate"),
    "panel": hasattr(bpy.types, "RV_PARCELLATION_PT_panel"),
    "operators": sorted(name for name in dir(bpy.ops.rv_parcellation) if not name.startswith("_")),
}
ui_modules = list(getattr(getattr(addon, "rv_addon", None), "MODULES", ()))
warm, warm_wheels = [], []
for _ in range(repeats):
    bpy.ops.preferences.addon_disable(module=module)
    _, seconds, wheels = enable()
    warm.append(seconds)
    warm_wheels.append(wheels)
bpy.ops.preferences.addon_disable(module=module)
print(json.dumps({"result": sorted(result), "enabled": addon is not None, "cold_s": cold, "warm_s": warm,
                  "cold_wheels_s": cold_wheels, "warm_wheels_s": warm_wheels,
                  "new_modules": new_modules, "ui_modules": ui_modules, "registered": registered,
                  "addon_file": getattr(addon, "__file__", None), "python": sys.version.split()[0],
                  "bpy": bpy.app.version_string}))
"""


def measure(repeats: int = 5, python: str = sys.executable, timeout: float = 300,
            bytecode_dir: str | None = None) -> dict:
    """One fresh interpreter's figures: cold and warm enable times (s), the modules the first enable imported.

    With ``bytecode_dir`` the interpreter writes and reads compiled bytecode there (``PYTHONPYCACHEPREFIX``;
    ``PYTHONDONTWRITEBYTECODE`` dropped), as a user's Blender does in the extension's folder; without it,
    as the environment says (this machine sets PYTHONDONTWRITEBYTECODE: every import compiles its source).
    """
    env = {k: v for k, v in os.environ.items() if k != "PYTHONPATH"}
    if bytecode_dir is not None:  # the repository folder in it: the same source paths in every process
        env.pop("PYTHONDONTWRITEBYTECODE", None)
        env["PYTHONPYCACHEPREFIX"] = bytecode_dir
        env["RV_BENCH_REPO_DIR"] = str(Path(bytecode_dir) / "repo")
    with tempfile.TemporaryDirectory() as cwd:  # not the checkout: its folder would be importable as a package
        run = subprocess.run([python, "-c", WORKER, str(ROOT), ADDON_MODULE, REPO_MODULE, str(repeats)],
                             capture_output=True, text=True, env=env, cwd=cwd, timeout=timeout)
    lines = [line for line in run.stdout.splitlines() if line.startswith("{")]
    if run.returncode != 0 or not lines:
        raise RuntimeError(f"the enable worker failed (exit {run.returncode}):\n"
                           f"{run.stdout[-3000:]}\n{run.stderr[-3000:]}")
    return json.loads(lines[-1])


def heavy_imports(new_modules: list[str]) -> list[str]:
    """The modules of :data:`HEAVY` (or their submodules) among ``new_modules``."""
    return sorted(m for m in new_modules if m.split(".")[0] in HEAVY)


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--processes", type=int, default=5, help="fresh interpreters (cold enables), default 5")
    parser.add_argument("--repeats", type=int, default=10, help="warm disable/enable cycles per process, default 10")
    parser.add_argument("--python", default=sys.executable, help="interpreter with bpy (default: this one)")
    args = parser.parse_args(argv)
    with tempfile.TemporaryDirectory() as bytecode:  # the first process compiles, the others read its bytecode
        compiling = measure(args.repeats, args.python, bytecode_dir=bytecode)
        runs = [measure(args.repeats, args.python, bytecode_dir=bytecode) for _ in range(args.processes)]
    first = runs[0]
    print(f"bpy {first['bpy']} on Python {first['python']}: {ADDON_MODULE}")
    for label, total, wheels, n in (
        ("first after installing (the sources compiled)", [compiling["cold_s"]], [compiling["cold_wheels_s"]], 1),
        ("first in a fresh Blender (bytecode cached, as from a user's second session on)", [r["cold_s"] for r in runs],
         [r["cold_wheels_s"] for r in runs], args.processes),
        ("again after disable", [t for r in runs for t in r["warm_s"]], [t for r in runs for t in r["warm_wheels_s"]],
         args.processes * args.repeats),
    ):
        addon = statistics.median(t - w for t, w in zip(total, wheels)) * 1e3
        print(f"enable, {label} (median of {n}): {statistics.median(total) * 1e3:.1f} ms in all, of which "
              f"{statistics.median(wheels) * 1e3:.1f} ms Blender's wheel extraction and {addon:.1f} ms the add-on's "
              "import and register (target <= 50 ms)")
    ours = [m for m in first["new_modules"] if m.startswith(ADDON_MODULE)]
    others = [m for m in first["new_modules"] if not m.startswith(ADDON_MODULE)]
    print(f"modules imported by the first enable: {len(ours)} of the extension, {len(others)} others"
          + (f" ({', '.join(others)})" if others else ""))
    heavy = heavy_imports(first["new_modules"])
    print("heavy imports at enable:", ", ".join(heavy) if heavy else "none")
    return 1 if heavy else 0


if __name__ == "__main__":
    sys.exit(main())

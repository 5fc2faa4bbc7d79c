#!/usr/bin/env python3
"""Build the Blender extension zip(s) of rv_parcellation, wheels included, and validate them.

    python tools/build_extension.py                       # this machine's platform
    python tools/build_extension.py --platform all        # one zip per supported platform
    python tools/build_extension.py --platform linux-x64 --offline --output-dir dist

1. The wheels listed in ``blender_manifest.toml`` (the single source of truth: exact file names)
   for the chosen platform are downloaded into ``./wheels/`` with ``pip download --only-binary=:all:
   --no-deps`` (once; ``--offline`` uses the cache only and fails if a wheel is missing).
2. The source is staged in a temporary folder with a manifest for that one platform (its
   ``platforms`` and ``wheels`` narrowed to it) and only its wheels.
3. Blender's own extension tool (``blender_ext.py`` from the installed ``bpy`` module, run with this
   plain Python) builds ``<output-dir>/rv_parcellation-<version>-<platform>.zip`` and validates it.
"""
from __future__ import annotations

import argparse
import functools
import importlib.util
import re
import shutil
import subprocess
import sys
import tempfile
import tomllib
from dataclasses import dataclass
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
MANIFEST = "blender_manifest.toml"
WHEEL_DIR = ROOT / "wheels"
PYTHON_VERSION = "3.11"  # Blender 4.2-5.0 run CPython 3.11; the wheels are cp311.
REQUIRED = ("scipy", "pygeodesic", "pytetwild")
NEVER_BUNDLED = ("numpy",)  # Blender ships numpy; a second copy breaks its own modules.
# Not copied into the staging folder (large or generated); the manifest's [build] patterns filter the rest.
STAGE_IGNORE = (".git", "wheels", "dist", "build", "__pycache__", "*.egg-info", ".pytest_cache", "*.zip")


class BuildError(RuntimeError):
    pass


@dataclass(frozen=True)
class Wheel:
    path: str  # as written in the manifest, "./wheels/<file>"
    name: str  # distribution name as in the file name (pytetwild)
    version: str
    python_tag: str
    abi_tag: str
    platform_tags: tuple[str, ...]

    @property
    def filename(self) -> str:
        return self.path.rsplit("/", 1)[-1]

    @classmethod
    def parse(cls, path: str) -> "Wheel":
        filename = path.rsplit("/", 1)[-1]
        parts = filename[: -len(".whl")].split("-") if filename.endswith(".whl") else []
        if len(parts) not in (5, 6):
            raise BuildError(f"{MANIFEST}: {path!r} is not a wheel file name (name-version-python-abi-platform.whl)")
        return cls(path, parts[0], parts[1], parts[-3], parts[-2], tuple(parts[-1].split(".")))

    def fits(self, platform: str) -> bool:
        """Whether Blender's extension tool puts this wheel in the package for ``platform``."""
        return blender_ext_module().blender_platform_compatible_with_wheel_platform_from_filepath(platform, self.path)


def read_manifest(root: Path = ROOT) -> dict:
    with open(root / MANIFEST, "rb") as fh:
        return tomllib.load(fh)


def manifest_wheels(manifest: dict) -> list[Wheel]:
    return [Wheel.parse(path) for path in manifest.get("wheels", [])]


def wheels_for(manifest: dict, platform: str) -> list[Wheel]:
    """The manifest's wheels for one platform; BuildError unless it has each required package once."""
    if platform not in manifest.get("platforms", []):
        raise BuildError(f"platform {platform!r} is not supported (manifest platforms: {manifest.get('platforms')})")
    chosen = [w for w in manifest_wheels(manifest) if w.fits(platform)]
    names = [w.name.lower() for w in chosen]
    for name in NEVER_BUNDLED:
        if name in names:
            raise BuildError(f"{MANIFEST} bundles {name}: Blender ships it, remove that wheel")
    for name in REQUIRED:
        if names.count(name) != 1:
            raise BuildError(f"{MANIFEST} has {names.count(name)} {name} wheels for {platform}, needs exactly one")
    for w in chosen:
        if not w.path.startswith("./wheels/"):
            raise BuildError(f"{MANIFEST}: wheel {w.path!r} must be under ./wheels/")
        if w.python_tag not in ("py3", "cp311") and not w.python_tag.startswith("py3"):
            raise BuildError(f"{MANIFEST}: wheel {w.filename} is not for CPython {PYTHON_VERSION}")
    return chosen


def fetch_wheel(wheel: Wheel, offline: bool) -> Path:
    """The cached wheel file, downloaded from the package index first if needed."""
    target = WHEEL_DIR / wheel.filename
    if target.is_file():
        return target
    if offline:
        raise BuildError(f"{wheel.filename} is not in {WHEEL_DIR} and --offline was given: run once without it")
    WHEEL_DIR.mkdir(exist_ok=True)
    with tempfile.TemporaryDirectory(dir=WHEEL_DIR) as tmp:
        command = [sys.executable, "-m", "pip", "download", "--no-deps", "--only-binary=:all:",
                   "--python-version", PYTHON_VERSION, "--dest", tmp, f"{wheel.name}=={wheel.version}"]
        if wheel.platform_tags != ("any",):
            for tag in wheel.platform_tags:
                command += ["--platform", tag]
        print("downloading", wheel.filename, flush=True)
        run = subprocess.run(command, capture_output=True, text=True)
        got = sorted(p.name for p in Path(tmp).glob("*.whl"))
        if run.returncode != 0 or got != [wheel.filename]:
            raise BuildError(
                f"pip download of {wheel.filename} gave {got or 'nothing'} (exit {run.returncode}): the index "
                f"does not serve that file; update {MANIFEST}'s wheels list\n{run.stderr.strip()[-2000:]}"
            )
        shutil.move(str(Path(tmp) / wheel.filename), target)
    return target


def platform_manifest(text: str, platform: str, wheels: list[Wheel]) -> str:
    """The manifest text with ``platforms`` and ``wheels`` narrowed to one platform."""
    listed = "".join(f'\n  "{w.path}",' for w in wheels)
    text, n_platforms = re.subn(r"^platforms\s*=\s*\[[^\]]*\]", f'platforms = ["{platform}"]', text, flags=re.M)
    text, n_wheels = re.subn(r"^wheels\s*=\s*\[[^\]]*\]",
                             f"# Narrowed to {platform} by tools/build_extension.py.\nwheels = [{listed}\n]",
                             text, flags=re.M)
    if (n_platforms, n_wheels) != (1, 1):
        raise BuildError(f"{MANIFEST} must have one 'platforms = [...]' and one 'wheels = [...]' at the top level")
    parsed = tomllib.loads(text)
    if parsed["platforms"] != [platform] or parsed["wheels"] != [w.path for w in wheels]:
        raise BuildError(f"could not narrow {MANIFEST} to {platform}")
    return text


def blender_ext_script() -> Path:
    """blender_ext.py of the installed bpy module (Blender's extension command line tool)."""
    spec = importlib.util.find_spec("bpy")
    if spec is None or not spec.submodule_search_locations:
        raise BuildError("the bpy module is not installed (pip install bpy): its blender_ext.py builds the zip")
    for location in spec.submodule_search_locations:
        found = sorted(Path(location).glob("*/scripts/addons_core/bl_pkg/cli/blender_ext.py"))
        if found:
            return found[-1]
    raise BuildError(f"no */scripts/addons_core/bl_pkg/cli/blender_ext.py under {spec.submodule_search_locations}")


@functools.cache
def blender_ext_module():
    """blender_ext.py imported as a module, for its wheel-to-platform mapping."""
    spec = importlib.util.spec_from_file_location("_blender_ext", blender_ext_script())
    module = importlib.util.module_from_spec(spec)
    sys.modules[spec.name] = module
    spec.loader.exec_module(module)
    return module


def blender_ext(*args: str) -> None:
    command = [sys.executable, str(blender_ext_script()), *args]
    run = subprocess.run(command, capture_output=True, text=True)
    output = (run.stdout + run.stderr).strip()
    if run.returncode != 0:
        raise BuildError(f"blender_ext.py {args[0]} failed (exit {run.returncode}):\n{output}")
    if output:
        print(output, flush=True)


def build(platform: str, output_dir: Path, offline: bool) -> Path:
    """Build and validate the extension zip for one platform; returns its path."""
    manifest = read_manifest()
    wheels = wheels_for(manifest, platform)
    files = [fetch_wheel(w, offline) for w in wheels]
    output_dir.mkdir(parents=True, exist_ok=True)
    out = output_dir.resolve() / f"{manifest['id']}-{manifest['version']}-{platform.replace('-', '_')}.zip"
    with tempfile.TemporaryDirectory(prefix="rv_parcellation_stage_") as tmp:
        stage = Path(tmp) / manifest["id"]
        shutil.copytree(ROOT, stage, ignore=shutil.ignore_patterns(*STAGE_IGNORE))
        text = (ROOT / MANIFEST).read_text(encoding="utf-8")
        (stage / MANIFEST).write_text(platform_manifest(text, platform, wheels), encoding="utf-8")
        (stage / "wheels").mkdir()
        for path in files:
            shutil.copy2(path, stage / "wheels" / path.name)
        blender_ext("build", "--source-dir", str(stage), "--output-filepath", str(out))
    blender_ext("validate", str(out))
    return out


def this_platform() -> str:
    """This machine's Blender platform name (linux-x64, windows-x64, macos-arm64, ...)."""
    return blender_ext_module().platform_from_this_system()


def main(argv: list[str] | None = None) -> int:
    supported = read_manifest()["platforms"]
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--platform", choices=[*supported, "all"],
                        help="Blender platform to build for, or 'all' (default: this machine's)")
    parser.add_argument("--output-dir", type=Path, default=ROOT / "dist", help="where the zips go (default: dist/)")
    parser.add_argument("--offline", action="store_true", help="use the wheels cached in ./wheels/ only")
    args = parser.parse_args(argv)
    try:
        chosen = args.platform or this_platform()
        for platform in supported if chosen == "all" else [chosen]:
            print(f"built and validated: {build(platform, args.output_dir, args.offline)}", flush=True)
    except BuildError as error:
        print(f"error: {error}", file=sys.stderr)
        return 1
    return 0


if __name__ == "__main__":
    sys.exit(main())

"""The fast cases of tools/hostile.py, one child process each: exit 0 or 2 as expected, no traceback,
nothing written outside --out, no staging left, the inputs unchanged, and the answer where one is checked.
The whole set (69 cases, every command) is ``python tools/hostile.py``."""
import importlib.util
import sys
from pathlib import Path

import pytest

TOOL = Path(__file__).resolve().parents[1] / "tools" / "hostile.py"
FAST = ("strain pre.obj post.obj: the first is the reference", "strain against a mirrored frame",
        "template of a surface and its mirror", "compare B of another topology with A's landmark numbers",
        "batch: links planted in its folder", "two runs into one new --out at once", "remesh to the smallest edge",
        "parcellate with ES collapsed to a point", "cycle: a superscript digit in a frame name",
        "cycle with one vertex pushed through", "parcellate a NaN vertex", "batch --dask 'not an address'")


def _tool():
    spec = importlib.util.spec_from_file_location("hostile", TOOL)
    module = importlib.util.module_from_spec(spec)
    sys.modules[spec.name] = module
    spec.loader.exec_module(module)
    return module


hostile = _tool()


@pytest.fixture(scope="module")
def inputs(tmp_path_factory):
    folder = tmp_path_factory.mktemp("hostile_inputs")
    hostile.make_inputs(folder, huge=False)
    return folder


@pytest.mark.skipif(sys.platform == "win32", reason="links need privileges on Windows")
@pytest.mark.parametrize("name", FAST)
def test_a_hostile_command_line_keeps_the_contract(inputs, tmp_path, name):
    case = next(c for c in hostile.cases() if c.name == name)
    try:
        broken = hostile.run_case(case, inputs, tmp_path)
        assert broken is None, broken
    finally:
        hostile.clean_after(inputs)

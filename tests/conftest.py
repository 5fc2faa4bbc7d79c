"""Shared pytest fixtures."""
import functools
import socket
from pathlib import Path

import pytest
from support.shapes import SHARED_DATA  # one definition of where ../shared/data is

PACKAGE_INDEX = ("pypi.org", 443)


@pytest.fixture
def shared_data() -> Path:
    """The shared test data folder (../shared/data beside the repository); skips the test when it is absent."""
    if not SHARED_DATA.is_dir():
        pytest.skip(f"shared test data not found at {SHARED_DATA} (a fresh checkout has no ../shared)")
    return SHARED_DATA


@functools.lru_cache(maxsize=1)
def _package_index_reachable() -> bool:
    try:
        socket.create_connection(PACKAGE_INDEX, timeout=5).close()
        return True
    except OSError:
        return False


@pytest.fixture
def package_index():
    """For tests marked ``network``: call it to skip the test when the package index cannot be reached."""
    def require():
        if not _package_index_reachable():
            pytest.skip(f"the package index {PACKAGE_INDEX[0]} cannot be reached (tests marked 'network' need it)")
    return require


@pytest.fixture(scope="session")
def blender(tmp_path_factory):
    """bpy (Blender as a module), imported once per session with its user folders in a temporary folder.

    Shared by every tests/test_blender*.py file (bpy can be imported once per process); see
    tests/support/blender.py.
    """
    from support.blender import start_blender, stop_blender

    session = start_blender(tmp_path_factory.mktemp("blender_user"))
    yield session
    stop_blender(session)


@pytest.fixture(autouse=True)
def empty_scene(request):
    """Every Blender test starts from an empty scene (so a failed assertion leaves nothing for the next)."""
    if "blender" in request.fixturenames:
        request.getfixturevalue("blender").bpy.ops.wm.read_homefile(use_empty=True)
    yield


@pytest.fixture
def dev_addon(blender):
    """The extension enabled from the source folder (and the installed copy, if any, disabled)."""
    from support.blender import DEV_MODULE, INSTALLED_MODULE, disable, enable

    disable(blender.bpy, INSTALLED_MODULE)
    return enable(blender.bpy, DEV_MODULE)

"""Shared pytest fixtures."""
import functools
import socket
from pathlib import Path

import pytest

SHARED_DATA = Path(__file__).resolve().parents[1].parent / "shared" / "data"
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

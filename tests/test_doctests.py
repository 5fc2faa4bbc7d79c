"""The Examples of the public functions' docstrings run as they are written."""
import doctest
import importlib

import pytest

MODULES = ["mesh.repair", "mesh.volume", "mesh.surface_checks", "mesh.stretch", "inputs.prepare",
           "parcellation.single_frame", "parcellation.cycle", "strain.surface_strain", "landmarks"]


@pytest.mark.parametrize("name", MODULES)
def test_the_examples_run(name):
    module = importlib.import_module(f"rv_parcellation.core.{name}")
    result = doctest.testmod(module, optionflags=doctest.ELLIPSIS | doctest.NORMALIZE_WHITESPACE)
    assert result.attempted > 0 and result.failed == 0, result

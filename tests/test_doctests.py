"""The Examples of the public functions' docstrings run as they are written, and every function the package
exports has some."""
import doctest
import importlib
import inspect

import pytest

import rv_parcellation.core as core

# Modules whose docstrings show more than their exported functions (helpers with Examples of their own).
EXTRA_MODULES = {"mesh.volume", "mesh.stretch", "inputs.phantom", "sidebar.beat_measures", "mesh.manifold",
                 "sidebar.map_lines"}
EXPORTED_FUNCTIONS = sorted(name for name in core.__all__ if inspect.isfunction(getattr(core, name)))
MODULES = sorted(EXTRA_MODULES | {core._EXPORTS[name] for name in EXPORTED_FUNCTIONS})


@pytest.mark.parametrize("name", EXPORTED_FUNCTIONS)
def test_every_exported_function_has_examples(name):
    tests = doctest.DocTestFinder(recurse=False).find(getattr(core, name), name)
    assert sum(len(t.examples) for t in tests) >= 2, f"{name}'s docstring has no Examples section"


@pytest.mark.parametrize("name", MODULES)
def test_the_examples_run(name):
    module = importlib.import_module(f"rv_parcellation.core.{name}")
    result = doctest.testmod(module, optionflags=doctest.ELLIPSIS | doctest.NORMALIZE_WHITESPACE)
    assert result.attempted > 0 and result.failed == 0, result

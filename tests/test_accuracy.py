"""Accuracy at the default settings: every regional volume within 0.3% of a converged one, on regular
surfaces and on triangulations as real files have them (anisotropic, jittered, fan-capped valves, open
in two patches). The converged reference is half fTetWild's default edge length, fully optimised,
refined once; it is stored (tests/data/accuracy_references.json, remade by tools/make_references.py,
checked against a fingerprint of each surface) because computing it was 95% of these tests' time
(benchmarks/bench_accuracy.py compares it with a quarter-edge mesh and prints the README's table)."""
from __future__ import annotations

import numpy as np
import pytest
from support.accuracy_cases import PHANTOM_CASES, TOMTEC_CASES, phantom_case, regional, stored_reference, tomtec_case

from rv_parcellation.core.parcellation.tetrahedralise import DEFAULT_MESH

TARGET = 0.003


def assert_accurate(name, surface):
    reference = stored_reference(name, surface)
    default = regional(surface, DEFAULT_MESH)
    error = default / reference - 1
    print(f"regional error vs converged: {np.round(100 * error, 3).tolist()} %")
    assert np.abs(error).max() <= TARGET


@pytest.mark.parametrize("name", PHANTOM_CASES)
def test_default_mesh_is_within_a_third_of_a_percent_on_the_phantoms(name):
    assert_accurate(name, phantom_case(name))


@pytest.mark.parametrize("fan_capped", [False, True])
def test_default_mesh_is_within_a_third_of_a_percent_on_the_shared_tomtec_frame(shared_data, fan_capped):
    assert_accurate(TOMTEC_CASES[fan_capped], tomtec_case(fan_capped))

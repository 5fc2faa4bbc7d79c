"""core/sidebar/remodel_regions.py: one case remodelled with its regional change, back in the input's numbering."""
from __future__ import annotations

import numpy as np
import pytest

from rv_parcellation.core.errors import OptionError
from rv_parcellation.core.inputs.phantom import make_phantom, open_two_patch_export
from rv_parcellation.core.inputs.prepare import prepare_surface
from rv_parcellation.core.mesh.volume import enclosed_volume_ml
from rv_parcellation.core.remodelling.cases import load_case
from rv_parcellation.core.sidebar.remodel_regions import case_with_target, remodel_with_regions, to_input_numbering


def test_case_with_target_replaces_only_the_target():
    case = load_case("rvot_circumferential")
    assert case_with_target("rvot_circumferential") == case
    changed = case_with_target(case, target_percent=3.0)
    assert (changed.target_ml, changed.target_percent) == (None, 3.0)
    assert changed.landmark == case.landmark and changed.omega_mm == case.omega_mm
    assert case_with_target("global_scaling", target_ml=1.5).target_ml == 1.5
    with pytest.raises(OptionError, match="not both"):
        case_with_target(case, target_ml=1.0, target_percent=1.0)
    with pytest.raises(OptionError, match="no remodelling preset"):
        case_with_target("no_such_case")


def test_an_open_surface_comes_back_in_its_own_numbering():
    vertices, faces = open_two_patch_export(make_phantom(resolution=20))
    prepared = prepare_surface(vertices, faces)
    assert len(prepared.vertices_mm) != len(vertices)  # seams merged, cap centres added
    back = to_input_numbering(prepared, vertices, prepared.vertices_mm)
    np.testing.assert_allclose(back, vertices, rtol=0, atol=2e-4)  # merged twins lie within the merge tolerance
    moved = to_input_numbering(prepared, vertices, prepared.vertices_mm + [1.0, 2.0, 3.0])
    np.testing.assert_allclose(moved - back, np.tile([1.0, 2.0, 3.0], (len(vertices), 1)), atol=1e-12)


def test_remodel_with_regions_reaches_the_target_and_splits_it_by_region():
    phantom = make_phantom(resolution=20)
    v, f = phantom.ed_vertices_mm, phantom.faces
    prepared = prepare_surface(v, f, phantom.landmarks)
    done = remodel_with_regions(v, prepared, case_with_target("global_scaling", target_ml=1.0))
    assert enclosed_volume_ml(done.input_vertices_mm, f) - enclosed_volume_ml(v, f) == pytest.approx(1.0, abs=1e-9)
    delta = done.outcome.delta_ml
    assert delta["total"] == pytest.approx(sum(delta[r] for r in ("inlet", "outflow", "apical")))
    assert delta["total"] == pytest.approx(1.0, abs=0.05)
    assert done.outcome.accuracy_percent > 95.0  # a scaling grows every region in proportion
    assert set(done.reference_ml) == {"inlet", "outflow", "apical"}
    with pytest.raises(OptionError, match="'cubic'"):
        remodel_with_regions(v, prepared, load_case("global_scaling"), method="cubic")

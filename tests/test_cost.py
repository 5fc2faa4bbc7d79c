"""Cost known up front: a surface past the size limit is refused before any work, with the ways forward."""
from __future__ import annotations

import pytest
from support.shapes import write_phantom_pair

from rv_parcellation.core.cli import main
from rv_parcellation.core.errors import SurfaceError
from rv_parcellation.core.inputs.phantom import make_phantom
from rv_parcellation.core.mesh import cost


@pytest.fixture(scope="module")
def pair(tmp_path_factory):
    return write_phantom_pair(tmp_path_factory.mktemp("pair"), make_phantom(resolution=20))


def test_a_surface_past_the_limit_is_refused_unless_allowed():
    with pytest.raises(SurfaceError, match="remesh it coarser.*--distances heat.*--allow-large"):
        cost.check_surface_size(cost.LARGE_SURFACE_VERTICES + 1)
    with cost.size_policy(allow_large=True):
        assert cost.check_surface_size(cost.LARGE_SURFACE_VERTICES + 1).vertices == cost.LARGE_SURFACE_VERTICES + 1
    with cost.size_policy(distances="heat"):  # the heat method goes further
        cost.check_surface_size(cost.LARGE_SURFACE_VERTICES + 1)
        with pytest.raises(SurfaceError, match="100000-vertex limit"):
            cost.check_surface_size(cost.LARGE_SURFACE_VERTICES_HEAT + 1)
    cost.check_surface_size(cost.LARGE_SURFACE_VERTICES)  # the policy is back to its default outside


def test_the_command_line_refuses_before_any_work_and_says_the_estimate(pair, tmp_path, capsys, monkeypatch):
    ed, _, lm = pair
    monkeypatch.setattr(cost, "LARGE_SURFACE_VERTICES", 100)
    out = tmp_path / "out"
    assert main(["parcellate", str(ed), "--landmarks", str(lm), "--out", str(out)]) == 2
    err = capsys.readouterr().err
    assert "past the 100-vertex limit" in err and "a frame with exact geodesics" in err
    assert not out.exists() and not list(tmp_path.glob(".*"))
    monkeypatch.setattr(cost, "SAY_ABOVE_S", 0.0)
    assert main(["parcellate", str(ed), "--landmarks", str(lm), "--allow-large"]) == 0
    assert "vertices: about" in capsys.readouterr().err


def test_a_remeshing_that_would_pass_the_limit_is_refused_before_it_runs(pair, tmp_path, capsys):
    ed, _, lm = pair
    assert main(["remesh", str(ed), "--landmarks", str(lm), "--edge-mm", "0.25", "--out", str(tmp_path / "r")]) == 2
    err = capsys.readouterr().err
    assert "remeshed to 0.25 mm edges has" in err and "--allow-large" in err

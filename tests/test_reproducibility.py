"""Cohort reproducibility: pairs of readings compared, the mean errors, a broken pair reported."""
from __future__ import annotations

import csv

import pytest
from support.shapes import rotation

from rv_parcellation.core.cli import main
from rv_parcellation.core.errors import OptionError
from rv_parcellation.core.inputs.phantom import make_phantom
from rv_parcellation.core.io import write_vtk_polydata
from rv_parcellation.core.jobs.reproducibility_job import read_pairs, run_reproducibility
from rv_parcellation.core.landmarks import save_landmarks_json


@pytest.fixture(scope="module")
def cohort(tmp_path_factory):
    """Subject s1 read twice identically (up to a rigid motion); s2 read with a 2% larger second reading."""
    folder = tmp_path_factory.mktemp("pairs")
    p = make_phantom(resolution=20)
    r = rotation((0.4, -0.2, 1.0))
    write_vtk_polydata(folder / "s1_a.vtk", p.ed_vertices_mm, p.faces)
    write_vtk_polydata(folder / "s1_b.vtk", p.ed_vertices_mm @ r.T + 3.0, p.faces)
    for name, scale in (("s2_a", 1.0), ("s2_b", 1.02)):
        write_vtk_polydata(folder / f"{name}.vtk", scale * p.ed_vertices_mm, p.faces)
        write_vtk_polydata(folder / f"{name}_es.vtk", scale * p.es_vertices_mm, p.faces)
    save_landmarks_json(folder / "lm.json", p.landmarks)
    rows = ["subject,a,b,es_a,es_b,landmarks", "s1,s1_a.vtk,s1_b.vtk,,,lm.json",
            "s2,s2_a.vtk,s2_b.vtk,s2_a_es.vtk,s2_b_es.vtk,lm.json", "s3,missing.vtk,s1_b.vtk,,,lm.json"]
    (folder / "pairs.csv").write_text("\n".join(rows) + "\n")
    return folder


def test_pairs_are_compared_and_summarised(cohort, tmp_path):
    result = run_reproducibility(cohort / "pairs.csv", tmp_path, align=True)
    rows = {r["subject"]: r for r in result.rows}
    assert rows["s1"]["dice"] == pytest.approx(1.0, abs=2e-3)  # a rigid motion: the same volume
    assert rows["s1"]["total_volume_error_ml"] == pytest.approx(0.0, abs=1e-9)
    assert rows["s1"]["node_to_node_mm"] < 1e-9  # aligned by the landmarks: the same vertices
    unaligned = run_reproducibility(cohort / "pairs.csv").rows[0]
    assert unaligned["dice"] < 0.9 and unaligned["total_volume_error_ml"] == pytest.approx(0.0, abs=1e-9)
    assert rows["s2"]["total_volume_error_ml"] == pytest.approx((1.02**3 - 1) * rows["s2"]["total_edv_a_ml"],
                                                                rel=1e-3)
    assert abs(rows["s2"]["total_ef_a_percent"] - rows["s2"]["total_ef_b_percent"]) < 0.3  # EF has no size
    assert "missing.vtk" in rows["s3"]["error"]
    summary = result.summary
    assert (summary["pairs"], summary["compared"]) == (3, 2)
    assert summary["total_edv_rel_error_percent"] == pytest.approx(
        (abs(rows["s1"]["total_edv_b_ml"] - rows["s1"]["total_edv_a_ml"]) * 200
         / (rows["s1"]["total_edv_b_ml"] + rows["s1"]["total_edv_a_ml"])
         + abs(rows["s2"]["total_edv_b_ml"] - rows["s2"]["total_edv_a_ml"]) * 200
         / (rows["s2"]["total_edv_b_ml"] + rows["s2"]["total_edv_a_ml"])) / 2, rel=1e-9)
    assert summary["total_ef_mean"] == pytest.approx(rows["s2"]["total_ef_a_percent"], abs=0.3)  # only s2 has ES
    written = list(csv.DictReader(open(tmp_path / "reproducibility.csv")))
    assert [r["subject"] for r in written] == ["s1", "s2", "s3"]
    assert "| total |" in (tmp_path / "reproducibility.md").read_text()
    assert summary["with_ef"] == 1  # the header said "2 of 2 pairs compared" above EF rows of one pair
    assert "EF over the 1 of them with both readings' ES frames" in (tmp_path / "reproducibility.md").read_text()


def test_a_bad_manifest_names_its_line(tmp_path, capsys):
    (tmp_path / "m.csv").write_text("subject,a,b,es_a,es_b\ns1,a.vtk,b.vtk,a_es.vtk,\n")
    with pytest.raises(OptionError, match="line 2: give ES surfaces for both"):
        read_pairs(tmp_path / "m.csv")
    (tmp_path / "n.csv").write_text("subject,first\ns1,a.vtk\n")
    assert main(["reproducibility", str(tmp_path / "n.csv")]) == 2
    assert "columns subject and a and b" in capsys.readouterr().err

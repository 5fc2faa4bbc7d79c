"""core/sidebar/report_tables.py: a report's tables from stored figures are the command line's tables."""
from __future__ import annotations

import json

from rv_parcellation.core.inputs.phantom import make_phantom
from rv_parcellation.core.outputs.results import frame_rows, write_outputs
from rv_parcellation.core.parcellation.single_frame import parcellate
from rv_parcellation.core.sidebar.report_tables import (
    REPORT_FIGURE,
    StoredFrame,
    report_names,
    write_report_tables,
)


def test_stored_figures_give_the_command_lines_volumes_csv(tmp_path):
    phantom = make_phantom(resolution=20)
    result = parcellate(phantom.ed_vertices_mm, phantom.faces, phantom.landmarks)
    stored = StoredFrame(dict(result.volumes_ml), float(result.enclosed_volume_ml),
                         float(result.relative_volume_difference))
    rows = frame_rows({"ed": stored}, {})
    assert rows == frame_rows({"ed": result}, {})

    (tmp_path / "cli").mkdir()
    (tmp_path / "report").mkdir()
    write_outputs(tmp_path / "cli", {"ed": result}, {"ed": phantom.ed_vertices_mm}, phantom.faces,
                  {"subject": "phantom"}, {})
    names = report_names()
    assert names == ["volumes.csv", REPORT_FIGURE, "result.json"] and report_names(False)[-1] == "result.json"
    written = write_report_tables(tmp_path / "report", rows, {"subject": "phantom"}, names)
    assert [p.name for p in written] == ["volumes.csv", "result.json"]
    assert (tmp_path / "report" / "volumes.csv").read_text() == (tmp_path / "cli" / "volumes.csv").read_text()
    document = json.loads((tmp_path / "report" / "result.json").read_text())
    cli = json.loads((tmp_path / "cli" / "result.json").read_text())
    assert list(document) == ["subject", "frames", "files"] and document["files"] == names
    assert document["frames"] == cli["frames"]

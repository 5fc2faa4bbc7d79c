"""core/sidebar/beat_measures.py: the sidebar's Cycle and Strain as one core call each, without bpy."""
from __future__ import annotations

import numpy as np
import pytest

from rv_parcellation.core.inputs.phantom import make_phantom, phantom_sequence
from rv_parcellation.core.parcellation.clipping import REGIONS
from rv_parcellation.core.sidebar.beat_measures import frame_strain, measure_beat
from rv_parcellation.core.strain.surface_strain import regional_strain


@pytest.fixture(scope="module")
def beat():
    phantom = make_phantom(resolution=20)
    frames, times = phantom_sequence(phantom, 5)
    return phantom, frames, times


def test_a_measured_beat_gives_the_command_line_rows_and_a_region_on_every_face(beat):
    phantom, frames, times = beat
    lines = []
    measured = measure_beat(frames, phantom.faces, phantom.landmarks, times_ms=times, name="phantom",
                            progress=lines.append)
    cycle = measured.cycle
    # one line per frame, the line rvparc cycle prints (ED first, then ES, then the others in order)
    order = [cycle.ed, cycle.es] + [k for k in range(len(frames)) if k not in (cycle.ed, cycle.es)]
    assert lines == [f"phantom: {cycle.frames[k].progress_line()}" for k in order]
    assert all(" ml, " in line and " mesh, " in line for line in lines)
    assert [row["frame"] for row in measured.rows] == list(range(len(frames)))
    assert (cycle.ed, cycle.es) == (int(np.argmax([r["total_ml"] for r in measured.rows])),
                                    int(np.argmin([r["total_ml"] for r in measured.rows])))
    for region in REGIONS:  # the rows are the cycle's volumes, and the strain columns are there
        assert measured.rows[cycle.es][f"{region}_ml"] == cycle.frames[cycle.es].volumes_ml[region]
    assert measured.rows[cycle.ed]["strain_area_whole"] == 0.0 and measured.rows[cycle.es]["strain_area_whole"] < 0
    regions = measured.face_regions
    assert regions.shape == (len(measured.beat.sequence.faces),) and set(regions) == {0, 1, 2}


def test_frame_strain_is_the_regional_strain_of_the_prepared_reference(beat):
    phantom, frames, _ = beat
    valve = phantom.valve_faces
    measured = frame_strain(frames[0], frames[2], phantom.faces, phantom.landmarks, valve)
    p = measured.prepared
    expected = regional_strain(p.vertices_mm, p.carry_frame(frames[2]), p.faces, p.landmarks, p.valve_faces)
    for component in ("longitudinal", "circumferential", "area"):
        assert measured.result.mean_strain["small"][component] == expected.mean_strain["small"][component]
    assert p.valve_faces.sum() == valve.sum()  # the given valve faces are kept through the preparation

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


def test_a_beat_measured_with_another_edge_length_uses_it_and_records_it(beat):
    """The sidebar's Cycle always used rvparc cycle's default mesh: its preference *Mesh Edge Length* (as
    ``rvparc cycle --edge-length``) now reaches the beat's volume mesh and result.json records it."""
    from rv_parcellation.core.errors import OptionError

    phantom, frames, times = beat
    default = measure_beat(frames[:3], phantom.faces, phantom.landmarks, times_ms=times[:3])
    coarse = measure_beat(frames[:3], phantom.faces, phantom.landmarks, times_ms=times[:3], edge_length_fraction=0.1)
    assert default.mesh_settings.edge_length_fraction == 0.05 and coarse.mesh_settings.edge_length_fraction == 0.1
    assert coarse.job().document["mesh_settings"]["edge_length_fraction"] == 0.1
    assert default.job().document["mesh_settings"]["edge_length_fraction"] == 0.05
    # twice the edge length: fewer tetrahedra before refinement (measured with the one-pass mesh the beat
    # keeps: about 1,250 against 1,650; fTetWild's one pass stops short of its target length)
    assert coarse.cycle.mesh_levels[0] < 0.85 * default.cycle.mesh_levels[0]
    for ours, theirs in zip(coarse.rows, default.rows):  # refined to the same accuracy target
        assert ours["total_ml"] == pytest.approx(theirs["total_ml"], rel=3e-3)
    with pytest.raises(OptionError, match="between 0.002 and 0.5"):
        measure_beat(frames[:2], phantom.faces, phantom.landmarks, edge_length_fraction=0.9)

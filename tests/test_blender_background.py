"""Long work in the background (rv_addon/background.py): Cycle and Remodel run modal, Esc cancels, nothing written.

Headless Blender has no event loop (it refuses an INVOKE call of a modal operator), so these tests drive
the modal operator's own methods on a stand-in for its instance: ``start`` (what invoke does), then
``modal`` with the events the interface sends (TIMER every 0.2 s, ESC).
"""
from __future__ import annotations

import importlib
import time
from types import SimpleNamespace

import pytest
from support.beat import VolumeMeshReplay, beat_object, reference_landmarks
from support.blender import DEV_MODULE, DirectCall, relative, skip_without_bpy

skip_without_bpy()

CYCLE = "RV_PARCELLATION_OT_parcellate_cycle"
REMODEL = "RV_PARCELLATION_OT_remodel"
TIMER, ESC = SimpleNamespace(type="TIMER", value="NOTHING"), SimpleNamespace(type="ESC", value="PRESS")


def _module(name):
    return importlib.import_module(f"{DEV_MODULE}.{name}")


def _phantom_beat(bpy, name: str, n_frames: int = 4):
    from rv_parcellation.core.inputs.phantom import make_phantom, phantom_sequence

    phantom = make_phantom(resolution=16)
    frames, times = phantom_sequence(phantom, n_frames=n_frames)
    sets = {k: getattr(phantom.landmarks, k) for k in ("apex", "tricuspid", "pulmonary")}
    return beat_object(bpy, name, frames, phantom.faces, sets, times, ed=-1, es=-1)


def _scene_state(bpy) -> tuple:
    """Everything Cycle or Remodel could write: objects, shape keys, attributes, keyframes, stored results,
    the scene's range, the active object."""
    objects = []
    for obj in sorted(bpy.data.objects, key=lambda o: o.name):
        mesh = obj.data if obj.type == "MESH" else None
        keys = [] if mesh is None or mesh.shape_keys is None else [k.name for k in mesh.shape_keys.key_blocks]
        curves = []
        for owner in (obj, mesh, mesh.shape_keys if mesh is not None else None):
            action = getattr(getattr(owner, "animation_data", None), "action", None)
            if action is not None:
                curves.append(action.name)
        objects.append((obj.name, keys, sorted(mesh.attributes.keys()) if mesh else [], curves,
                        len(obj.rv_cycle.frames) if mesh else 0, len(obj.rv_remodel.results) if mesh else 0))
    scene = bpy.context.scene
    return (objects, sorted(bpy.data.actions.keys()), scene.frame_start, scene.frame_end,
            bpy.context.view_layer.objects.active.name)


class WindowlessContext:
    """bpy.context without its window: the operator then adds no timer and no modal handler (both need a
    real operator instance), and the test sends the events itself."""

    window = None

    def __init__(self, context):
        self._context = context

    def __getattr__(self, name):
        return getattr(self._context, name)


def _drive(bpy, call, *, cancel_after: int | None = None, timeout_s: float = 300.0):
    """``start`` the operator, then send TIMER events (and ESC once ``cancel_after`` lines were told) until
    it ends: (its result, its job, the lines told when ESC was sent)."""
    context = WindowlessContext(bpy.context)
    assert call.start(context) == {"RUNNING_MODAL"}, call.reports
    job, told_at_escape, deadline = call._job, None, time.monotonic() + timeout_s
    while time.monotonic() < deadline:
        if cancel_after is not None and told_at_escape is None and (job.told >= cancel_after or job.finished):
            told_at_escape = job.told
            result = call.modal(context, ESC)
        else:
            result = call.modal(context, TIMER)
        if result != {"RUNNING_MODAL"}:
            return result, job, told_at_escape
        time.sleep(0.02)
    pytest.fail("the job did not end")


def test_a_job_counts_its_lines_and_stops_at_the_next_line_once_cancelled(blender, dev_addon):
    background, progress = _module("rv_addon.background"), _module("core.progress")

    def compute(tell):
        for k in range(400):
            tell(f"step {k}")
            time.sleep(0.005)
        return "done"

    work = background.LongWork("Count", compute, lambda context, outcome: None, steps=400, owner="nobody")
    job = background.Job(work).start()
    while job.told < 3:
        time.sleep(0.001)
    assert background.busy(SimpleNamespace(name="nobody"))
    job.cancel()
    assert job.wait(5.0)
    told = job.told
    assert 3 <= told <= 5 and 0 < job.fraction < 0.02  # it stopped at the next line, not at the end
    with pytest.raises(progress.Cancelled):
        job.result()
    assert not background.busy(SimpleNamespace(name="nobody"))  # concluded: the object is free again
    assert "Esc to cancel" not in job.status() and "cancelling" in job.status()


def test_a_job_runs_under_the_callers_size_policy_and_hands_back_its_error(blender, dev_addon):
    background, cost = _module("rv_addon.background"), _module("core.mesh.cost")
    errors = _module("core.errors")

    def allowed(_tell):
        return cost.large_allowed()

    for allow in (False, True):
        job = background.Job(background.LongWork("Policy", allowed, None, None, "p"), cost.size_policy(allow))
        assert job.start().wait(5.0) and job.result() is allow

    def fails(_tell):
        raise errors.SurfaceError("the surface has 2 components: keep one")

    job = background.Job(background.LongWork("Fails", fails, None, None, "f")).start()
    assert job.wait(5.0)
    with pytest.raises(errors.SurfaceError, match="2 components"):
        job.result()


def test_cycle_run_modal_gives_the_numbers_of_core_and_tells_a_line_per_frame(blender, dev_addon, monkeypatch):
    from rv_parcellation.core.sidebar.beat_measures import measure_beat

    bpy = blender.bpy
    obj = _phantom_beat(bpy, "modal beat")
    replay = VolumeMeshReplay(monkeypatch)
    call = DirectCall(getattr(bpy.types, CYCLE), keyframe=True, show_regions=False)
    result, job, _ = _drive(bpy, call)
    assert result == {"FINISHED"}, call.reports
    assert job.told == job.work.steps == 4 and job.fraction == 1.0
    assert job.line.startswith("modal beat: frame ") and " ml, " in job.line  # the line rvparc cycle prints
    assert call.reports[-1][1].startswith("modal beat: 4 frames (shape keys of the beat)")
    assert not _module("rv_addon.background").busy(obj)

    beat = dict(_module("rv_addon.cycle_tools").read_beat(obj), landmarks=reference_landmarks(obj))
    reference = measure_beat(**beat)
    assert replay.replayed == len(replay.made)
    rows = _module("rv_addon.cycle_properties").cycle_rows(obj)
    assert len(rows) == len(reference.rows) == 4
    for row, expected in zip(rows, reference.rows):
        for field in ("inlet_ml", "outflow_ml", "apical_ml", "total_ml"):
            assert relative(row[field], expected[field]) <= 1e-6, (row["frame"], field)


def test_cycle_cancelled_midway_leaves_the_scene_as_it_was(blender, dev_addon):
    bpy = blender.bpy
    obj = _phantom_beat(bpy, "cancelled beat", n_frames=6)
    before = _scene_state(bpy)
    call = DirectCall(getattr(bpy.types, CYCLE), keyframe=True, show_regions=True)
    assert call.poll(bpy.context)
    result, job, told_at_escape = _drive(bpy, call, cancel_after=1)
    assert result == {"CANCELLED"}
    assert call.reports == [({"WARNING"}, "Cycle of cancelled beat cancelled: nothing was changed")]
    assert job.told <= told_at_escape + 1 < job.work.steps  # it stopped within a frame, not at the end
    assert _scene_state(bpy) == before
    assert len(obj.rv_cycle.frames) == 0 and "rv_cycle_region" not in obj.data.attributes
    assert call.poll(bpy.context)  # the object is free for another run


def test_a_second_cycle_is_refused_while_one_runs_and_a_deleted_object_gets_nothing(blender, dev_addon):
    bpy = blender.bpy
    obj = _phantom_beat(bpy, "deleted beat")
    cls = getattr(bpy.types, CYCLE)
    call = DirectCall(cls, keyframe=True, show_regions=False)
    assert call.start(WindowlessContext(bpy.context)) == {"RUNNING_MODAL"}
    assert not cls.poll(bpy.context)  # this object is busy
    before = sorted(bpy.data.objects.keys())
    bpy.data.objects.remove(obj)
    assert call._job.wait(300.0)
    assert call.modal(WindowlessContext(bpy.context), TIMER) == {"CANCELLED"}
    assert call.reports[-1][0] == {"ERROR"} and "'deleted beat' was deleted, renamed or its mesh changed while " \
        "Parcellate Cycle ran: nothing was written" in call.reports[-1][1]
    assert sorted(bpy.data.objects.keys()) == [n for n in before if n != "deleted beat"]


def test_remodel_run_modal_makes_its_key_and_cancelled_makes_nothing(blender, dev_addon):
    from support.blender import landmark_groups, make_active, mesh_object

    from rv_parcellation.core.inputs.phantom import make_phantom

    bpy = blender.bpy
    phantom = make_phantom(resolution=16)
    sets = {k: getattr(phantom.landmarks, k) for k in ("apex", "tricuspid", "pulmonary")}
    obj = mesh_object(bpy, "modal remodel", phantom.ed_vertices_mm, phantom.faces, landmark_groups(sets))
    make_active(bpy, obj)
    properties = dict(preset="global_scaling", case_file="", target="ML", target_value=1.0, method="log",
                      geometry="BASIS", shape_key="", animate=False, seconds=3.0)
    before = _scene_state(bpy)
    call = DirectCall(getattr(bpy.types, REMODEL), **dict(properties, preset="inlet_circumferential"))
    result, job, told_at_escape = _drive(bpy, call, cancel_after=1)  # after the first step of the solver
    assert result == {"CANCELLED"} and job.work.steps is None
    assert job.told <= told_at_escape + 1 and job.line.startswith("inlet_circumferential: λ = ")  # in the solver
    assert _scene_state(bpy) == before and obj.data.shape_keys is None

    call = DirectCall(getattr(bpy.types, REMODEL), **properties)
    result, job, _ = _drive(bpy, call)
    assert result == {"FINISHED"}, call.reports
    assert [k.name for k in obj.data.shape_keys.key_blocks][-1] == "Remodel global_scaling"
    entry = obj.rv_remodel.results[-1]
    assert abs(entry.volume_after_ml - entry.volume_before_ml - 1.0) < 0.05
    assert job.line.startswith("global_scaling: +1.00 ml")


def test_the_status_bar_shows_the_job_and_is_given_back(blender, dev_addon):
    background = _module("rv_addon.background")
    job = background.Job(background.LongWork("Shown", lambda tell: tell("frame 0: ...") or 1, None, 4, "s"))
    assert job.start().wait(5.0)
    drawn, bars = {}, []

    class Layout:
        def row(self):
            return self

        def progress(self, **values):
            bars.append(values)

    class Workspace:
        def status_text_set(self, text):
            drawn["text"] = text

    context = SimpleNamespace(workspace=Workspace())
    background._status_bar(context, job)
    drawn["text"](SimpleNamespace(layout=Layout()), context)
    assert bars[0]["factor"] == 0.25 and bars[0]["type"] == "BAR"  # one of four lines told
    assert bars[0]["text"].startswith("Shown: 1 of 4 (") and bars[0]["text"].endswith("frame 0: ...  [Esc to cancel]")
    background._status_bar(context, None)
    assert drawn["text"] is None
    assert job.result() == 1

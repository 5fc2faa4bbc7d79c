"""Export Report: the command line's files into a folder the user picks.

After Parcellate Cycle in this session: exactly ``rvparc cycle``'s files, figures included, written by core's
:func:`~core.jobs.cycle_job.write_cycle_outputs` from the beat the cycle measured (:mod:`.kept_beats`). Else
the tables (volumes.csv, result.json, as the command line writes them): the whole beat's stored in
``Object.rv_cycle`` (a saved file keeps no more; the report says how to get the figures), or the frame
Parcellate stored, with a rendered figure of its region objects (:mod:`.report_render`).

The folder follows the command line's policy (:class:`rv_parcellation.core.outputs.output_folder.OutputFolder`):
files are written into a staging folder and moved in only when all are written, and a folder that already
holds this tool's results is refused unless Overwrite is ticked (the file browser asks first).
"""
from __future__ import annotations

import bpy
from bpy.props import BoolProperty, IntProperty, StringProperty

from . import cycle_properties, kept_beats, mesh_bridge, preferences, report_render, results
from .panel import SubPanel
from .running import progress, run_reported, ui


def _has_results(obj) -> bool:
    return results.stored_volumes(obj) is not None or bool(cycle_properties.cycle_rows(obj))


def _source(context):
    """The active RV surface with a stored parcellation or cycle, or None."""
    obj = context.active_object
    if obj is None or obj.type != "MESH" or obj.get(results.SOURCE_KEY) is not None:
        return None
    return obj if _has_results(obj) else None


def _landmark_indices(source) -> dict | None:
    landmarks = mesh_bridge.landmarks_from_vertex_groups(source)
    return None if landmarks is None else {k: getattr(landmarks, k).tolist() for k in mesh_bridge.VERTEX_GROUPS}


def _summary(source, report: list[str]) -> dict:
    """result.json's summary keys shared by both tables (as rvparc writes them)."""
    return {"subject": source.name, "regions": list(results.REGIONS), "report": report,
            "warnings": [line for line in report if line.startswith("warning:")],
            "landmarks": _landmark_indices(source)}


def _frame_tables(source) -> dict:
    """The volumes stored by Parcellate (one frame, 'ed'), as ``rvparc parcellate`` writes them."""
    from ..core.outputs.results import frame_rows
    from ..core.sidebar.report_tables import StoredFrame

    volumes, summary = results.stored_volumes(source)
    frame = StoredFrame(volumes, summary["enclosed_volume_ml"], summary["relative_volume_difference"],
                        summary.get("error_ml", {}))
    document = dict(_summary(source, summary.get("report", "").splitlines()),
                    distances=summary.get("distances", "geodesic"),
                    ejection_fraction_percent=None, timings_s={"ed": {"total": summary.get("seconds")}})
    return {"rows": frame_rows({"ed": frame}, {}), "document": document}


def _cycle_tables(source) -> dict:
    """The cycle stored by the Cycle operator (``Object.rv_cycle``), as ``rvparc cycle`` writes it."""
    from ..core.jobs.cycle_job import CYCLE_COLUMNS

    cycle = source.rv_cycle
    document = dict(_summary(source, cycle.report.splitlines()), ed_frame=cycle.ed, es_frame=cycle.es,
                    ejection_fraction_percent={r: cycle.ef_percent(r) for r in (*results.REGIONS, "total")})
    return {"rows": cycle_properties.cycle_rows(source), "document": document, "columns": CYCLE_COLUMNS, "indent": 1}


def _tables(source) -> dict:
    """write_report_tables' arguments: the whole beat when the cycle was run, else the parcellated frame."""
    return _cycle_tables(source) if cycle_properties.cycle_rows(source) else _frame_tables(source)


class RV_PARCELLATION_OT_export_report(bpy.types.Operator):
    """Write the volume tables (CSV, JSON) and a rendered figure of the regions into a folder"""

    bl_idname = "rv_parcellation.export_report"
    bl_label = "Export Report"
    bl_options = {"REGISTER"}  # writes files only: no undo step

    directory: StringProperty(name="Folder", subtype="DIR_PATH", description="Where the report goes")
    overwrite: BoolProperty(name="Overwrite", default=False,
                            description="Replace the results of an earlier report or rvparc run in the folder")
    figure: BoolProperty(name="Figure", default=True,
                         description="One parcellated frame: also render the region objects (Workbench) with a legend. "
                                     "A beat parcellated in this session always gets rvparc cycle's figures")
    width_px: IntProperty(name="Width", default=1200, min=200, max=8000, subtype="PIXEL",
                          description="The figure's width (its height is two thirds of it)")
    filter_folder: BoolProperty(default=True, options={"HIDDEN"})

    @classmethod
    def poll(cls, context):
        if _source(context) is None:
            cls.poll_message_set("Parcellate the active right-ventricle surface (or run its cycle) first")
            return False
        if context.active_object.mode != "OBJECT":
            cls.poll_message_set("Switch to Object Mode first")
            return False
        return True

    def invoke(self, context, event):
        if not self.directory and preferences.report_folder():
            self.directory = preferences.report_folder()  # the file browser opens there
        context.window_manager.fileselect_add(self)
        return {"RUNNING_MODAL"}

    def execute(self, context):
        with progress(context, 2) as step:
            return run_reported(self, lambda: self._export(context, step))

    def _export(self, context, step):
        from ..core.errors import OutputError
        from ..core.jobs.cycle_job import CYCLE_OUTPUTS, write_cycle_outputs
        from ..core.outputs.output_folder import OutputFolder
        from ..core.sidebar.report_tables import REPORT_FIGURE, report_names, write_report_tables

        if not self.directory:
            raise OutputError("choose a folder for the report")
        source = _source(context)
        has_cycle = bool(cycle_properties.cycle_rows(source))
        beat = kept_beats.kept(source) if has_cycle else None
        names = list(CYCLE_OUTPUTS) if beat is not None else report_names(self.figure)
        target = bpy.path.abspath(self.directory)
        try:
            folder = OutputFolder(target, names, self.overwrite)
        except OutputError as error:  # the command line's words, said in the sidebar's
            raise OutputError(str(error).replace("choose another --out", "choose another folder")
                              .replace("add --overwrite", "tick Overwrite")) from None
        with folder:
            if beat is not None:  # the beat measured in this session: exactly rvparc cycle's files
                write_cycle_outputs(folder.staging, beat.job())
            else:
                write_report_tables(folder.staging, files=names, **_tables(source))
                step(1)
                if self.figure:
                    report_render.render_figure(source, str(folder.path(REPORT_FIGURE)), self.width_px,
                                                self.width_px * 2 // 3)
            written = folder.commit()
        if beat is None and has_cycle:
            self.report({"WARNING"}, ui("the cycle's figures (volumes.png, strain.png, ed/es_regions.png) are drawn "
                                        "from its parcellation, which a saved file does not keep: run Parcellate "
                                        "Cycle again for them"))
        self.report({"INFO"}, ui("{name}: wrote {count} files to {folder}", name=source.name, count=len(written),
                                 folder=folder.target))


class RV_PARCELLATION_PT_report(SubPanel, bpy.types.Panel):
    """Report sub-panel (once the surface is parcellated): the export button."""

    bl_label = "Report"
    bl_options = {"DEFAULT_CLOSED"}

    @classmethod
    def poll(cls, context):
        return _source(context) is not None

    def draw(self, context):
        self.layout.operator(RV_PARCELLATION_OT_export_report.bl_idname, icon="EXPORT")
        obj = context.active_object
        if kept_beats.kept(obj) is not None:
            self.layout.label(text=ui("rvparc cycle's files, figures included"), icon="CHECKMARK")
        elif cycle_properties.cycle_rows(obj):
            self.layout.label(text=ui("Tables only: run Parcellate Cycle for the figures"), icon="INFO")
        elif not report_render.region_objects(obj):
            self.layout.label(text=ui("No region objects: the figure needs Parcellate again"), icon="ERROR")


CLASSES = (RV_PARCELLATION_OT_export_report, RV_PARCELLATION_PT_report)

"""What the cycle and strain operators store on an object, as property groups.

``Object.rv_cycle`` (:class:`RV_PARCELLATION_PG_cycle`): the beat parcellated, one
:class:`RV_PARCELLATION_PG_cycle_frame` per frame of ``Object.rv_beat`` (regional volumes in ml, how the
frame was meshed, its regional mean strain against ED), the ED and ES frames and the regional EF. Its
``inlet_ml``, ``outflow_ml``, ``apical_ml`` and ``total_ml`` are keyframed at each frame's scene frame, so
the graph editor plots the curves and the values follow the timeline. :func:`cycle_rows` gives the rows
of ``rvparc cycle``'s volumes.csv.

``Object.rv_strain`` (:class:`RV_PARCELLATION_PG_strain`): the regional mean strain of the frame last
shown by the Strain operator against ED (dimensionless, U − I).

Values are Blender floats (single precision: about 7 significant digits).
"""
from __future__ import annotations

import math

import bpy
from bpy.props import (
    BoolProperty,
    CollectionProperty,
    FloatProperty,
    FloatVectorProperty,
    IntProperty,
    PointerProperty,
    StringProperty,
)

from ..core.parcellation.regions import REGIONS

VOLUME_FIELDS = (*(f"{r}_ml" for r in REGIONS), "total_ml")
ERROR_FIELDS = tuple(f"{r}_error_ml" for r in REGIONS)
"""Each region's estimated discretisation error (ml), as volumes.csv has it."""
"""The per-frame volumes, which are also the keyframed (current) values of the cycle."""
STRAIN_REGIONS = (*REGIONS, "whole")
STRAIN_COMPONENTS = ("longitudinal", "circumferential", "area")
NAN = float("nan")


def _volume(name: str, description: str):
    return FloatProperty(name=name, description=description, unit="NONE", precision=2, default=NAN)


class RV_PARCELLATION_PG_named_value(bpy.types.PropertyGroup):
    """One named number (a strain column of volumes.csv)."""

    value: FloatProperty(name="Value", default=NAN)


class RV_PARCELLATION_PG_cycle_frame(bpy.types.PropertyGroup):
    """One frame of the beat, parcellated (NaN volumes: the frame was left out, the report says why)."""

    frame: IntProperty(name="Frame", description="Position in the beat (0-based)")
    key_name: StringProperty(name="Shape key", description="The shape key holding this frame")
    time_ms: FloatProperty(name="Time", description="Time in the beat (ms); NaN when the beat has none",
                           default=NAN)
    scene_frame: IntProperty(name="Scene frame", description="The timeline frame the volumes are keyed at")
    inlet_ml: _volume("Inlet", "Inlet volume (ml)")
    outflow_ml: _volume("RVOT", "Outflow (RVOT) volume (ml)")
    apical_ml: _volume("Apical", "Apical volume (ml)")
    total_ml: _volume("Total", "Sum of the three regions (ml)")
    enclosed_ml: _volume("Enclosed", "The frame's surface volume by the divergence theorem (ml)")
    inlet_error_ml: _volume("Inlet error", "Estimated discretisation error of the inlet volume (ml)")
    outflow_error_ml: _volume("RVOT error", "Estimated discretisation error of the RVOT volume (ml)")
    apical_error_ml: _volume("Apical error", "Estimated discretisation error of the apical volume (ml)")
    mesh: StringProperty(name="Mesh", description="ED, carried (the ED mesh moved here), fresh or failed")
    turned_over_tetrahedra: IntProperty(name="Turned over", description="Tetrahedra the carried mesh leaves "
                                        "turned over on this frame (counted in its error estimate); on a fresh "
                                        "frame, those that made it fresh. -1: not recorded (a frame left out, or "
                                        "a cycle stored by a version before 0.3.1; run Cycle again)", default=-1)
    crosses_itself: BoolProperty(name="Crosses itself", description="The frame's surface crosses itself: "
                                 "measured across the crossing, the mesh not refined for it (recorded with "
                                 "Turned over: not when that is -1)")
    strain: CollectionProperty(type=RV_PARCELLATION_PG_named_value, name="Strain",
                               description="Regional mean strain against ED, by volumes.csv column")


class RV_PARCELLATION_PG_cycle(bpy.types.PropertyGroup):
    """The beat parcellated: frames, ED and ES, EF, and the keyframed current volumes."""

    frames: CollectionProperty(type=RV_PARCELLATION_PG_cycle_frame)
    ed: IntProperty(name="ED frame", default=-1, min=-1)
    es: IntProperty(name="ES frame", default=-1, min=-1)
    ef_inlet: FloatProperty(name="Inlet EF", description="Inlet ejection fraction (%)", default=NAN)
    ef_outflow: FloatProperty(name="RVOT EF", description="Outflow (RVOT) ejection fraction (%)", default=NAN)
    ef_apical: FloatProperty(name="Apical EF", description="Apical ejection fraction (%)", default=NAN)
    ef_total: FloatProperty(name="Total EF", description="Ejection fraction of the three regions' sum (%)",
                            default=NAN)
    inlet_ml: _volume("Inlet", "Inlet volume at the current frame (ml; keyframed at each beat frame)")
    outflow_ml: _volume("RVOT", "RVOT volume at the current frame (ml; keyframed at each beat frame)")
    apical_ml: _volume("Apical", "Apical volume at the current frame (ml; keyframed at each beat frame)")
    total_ml: _volume("Total", "Total volume at the current frame (ml; keyframed at each beat frame)")
    n_vertices: IntProperty(name="Vertices", description="The mesh's vertex count when the cycle was run")
    report: StringProperty(name="Report", description="The preparation's and the cycle's report, one line each")

    def ef_percent(self, region: str) -> float:
        """EF of ``region`` (one of REGIONS or 'total'), percent."""
        return getattr(self, f"ef_{region}")


class RV_PARCELLATION_PG_strain(bpy.types.PropertyGroup):
    """Regional mean small strain (U − I) of one frame against ED, as last written to the face attributes."""

    reference: IntProperty(name="Reference frame", description="The ED frame (position in the beat)", default=-1)
    deformed: IntProperty(name="Frame", description="The frame whose strain is shown (-1: none yet)", default=-1)
    component: StringProperty(name="Colour", description="The component the colours show")
    colour_limit: FloatProperty(name="Colour range", description="± this strain is full blue / red")
    longitudinal: FloatVectorProperty(name="ε_ll", size=len(STRAIN_REGIONS), default=(NAN,) * len(STRAIN_REGIONS),
                                      description="Mean longitudinal strain: inlet, RVOT, apical, whole")
    circumferential: FloatVectorProperty(name="ε_cc", size=len(STRAIN_REGIONS),
                                         default=(NAN,) * len(STRAIN_REGIONS),
                                         description="Mean circumferential strain: inlet, RVOT, apical, whole")
    area: FloatVectorProperty(name="Area strain", size=len(STRAIN_REGIONS), default=(NAN,) * len(STRAIN_REGIONS),
                              description="Mean area strain: inlet, RVOT, apical, whole")


def _plain(value: float):
    """A stored float as volumes.csv has it: None where it is NaN (no value)."""
    return None if math.isnan(value) else float(value)


def cycle_rows(obj: bpy.types.Object) -> list[dict]:
    """The stored cycle as the rows of ``rvparc cycle``'s volumes.csv (:data:`core.jobs.cycle_job.CYCLE_COLUMNS`).

    ``frame``, ``time_ms`` (None without times), the regional volumes, ``total_ml``, ``enclosed_ml``, the
    error estimates, ``turned_over_tetrahedra`` and ``crosses_itself`` (None for a frame left out, and for a
    cycle stored by a version that did not record them: blank, not 0 and False), ``mesh``
    and the strain columns (None where a region has no myocardium); [] when the cycle has not been run.
    Values are single precision, as Blender stores them.
    """
    rows = []
    for frame in obj.rv_cycle.frames:
        row = {"frame": frame.frame, "time_ms": _plain(frame.time_ms)}
        fields = (*VOLUME_FIELDS, "enclosed_ml", *ERROR_FIELDS)
        row.update({field: _plain(getattr(frame, field)) for field in fields})
        row["mesh"] = frame.mesh
        recorded = frame.mesh != "failed" and frame.turned_over_tetrahedra >= 0
        row["turned_over_tetrahedra"] = frame.turned_over_tetrahedra if recorded else None
        row["crosses_itself"] = frame.crosses_itself if recorded else None
        row.update({item.name: _plain(item.value) for item in frame.strain})
        rows.append(row)
    return rows


CLASSES = (RV_PARCELLATION_PG_named_value, RV_PARCELLATION_PG_cycle_frame, RV_PARCELLATION_PG_cycle,
           RV_PARCELLATION_PG_strain)


def register_extras():
    bpy.types.Object.rv_cycle = PointerProperty(type=RV_PARCELLATION_PG_cycle)
    bpy.types.Object.rv_strain = PointerProperty(type=RV_PARCELLATION_PG_strain)


def unregister_extras():
    for name in ("rv_cycle", "rv_strain"):
        if hasattr(bpy.types.Object, name):
            delattr(bpy.types.Object, name)

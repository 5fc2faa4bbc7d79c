"""The paper's remodelling cases by name (kept apart from :mod:`.cases` so that Blender's add-on can list
them while it is enabled without building the cases' machinery)."""
from __future__ import annotations

__all__ = ["PAPER_CASES"]

PAPER_CASES = ("apex_circumferential", "apex_longitudinal", "inlet_circumferential", "inlet_longitudinal",
               "rvot_circumferential", "rvot_longitudinal", "global_circumferential", "global_longitudinal",
               "global_scaling")
"""The paper's nine cases, in the order of its tables."""

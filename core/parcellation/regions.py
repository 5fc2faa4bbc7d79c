"""The three regions' names, in the order of every table (kept apart from :mod:`.clipping`, which needs
numpy's machinery, so that Blender's add-on can name them while it is enabled without importing it)."""
from __future__ import annotations

__all__ = ["REGIONS", "REGION_LABELS"]

REGIONS = ("inlet", "outflow", "apical")
"""The regions' keys: inlet (tricuspid), outflow (RVOT, pulmonary), apical."""
REGION_LABELS = {"inlet": "Inlet", "outflow": "RVOT", "apical": "Apical"}
"""The regions' names as tables and figures print them."""

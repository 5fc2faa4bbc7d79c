"""Core numerics (no Blender)."""

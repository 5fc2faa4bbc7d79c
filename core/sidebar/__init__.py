"""The bpy-free half of the Blender panels: the beat's timeline, prepared beats, distance maps, landmarks
on a mesh, face colours, remodelled regions, report tables.
"""

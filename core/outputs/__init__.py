"""What a run writes: result tables and meshes, figures and plots, and the output folder (staged, locked,
never half written).
"""

"""Synthetic remodelling (paper §2.4): the local description, the reconstruction from prescribed strain,
the growth to a volume target, the cases (presets), and the validation tables.
"""

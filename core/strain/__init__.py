"""Anatomical directions (paper eq. 4–6) and strain: one pair of frames, and over the beat.
"""

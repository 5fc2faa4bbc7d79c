"""Files or arrays to a ready surface or sequence: repair and landmarks (prepare), a subject, a sequence
of frames, automatic landmark detection, and the generated phantom.
"""

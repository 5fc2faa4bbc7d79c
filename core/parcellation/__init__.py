"""The paper's §2.1 and the beat: surface distances (exact geodesics, the heat method), the volume mesh
(fTetWild), the harmonic extension, the clipping into regions, one frame, ED/ES and EF, the mesh carried
over the beat, and the cycle.
"""

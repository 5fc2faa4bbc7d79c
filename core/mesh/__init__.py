"""Geometry with no anatomy: topology, volumes, intersections, surface checks, surface meshing, repair,
isotropic remeshing, closest points, cotangent operators, and what a surface's size costs. Imports only
:mod:`..errors`.
"""

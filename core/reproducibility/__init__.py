"""Shape differences between two readings, the template (registration) partition, and landmarks carried
to a remeshing (paper §3.4–3.5).
"""

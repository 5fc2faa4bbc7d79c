"""Figures of the anatomical frame and strain (the targets of the strain issue), as medians, in this process.

    python benchmarks/bench_strain.py [--repeats 7]

At ~2k and ~40k vertices (a phantom, and one subdivided twice): the anatomical frame of the reference
(one sparse solve and the per-face directions), the strain of one further frame with its regional means
(the triangle split done once per reference), and a 25-frame beat (the frame, the split and 24 further
frames). The geodesic distances, shared with the parcellation, are computed once and not timed. Targets: the frame in
<= 50 ms and each further frame's strain in <= 10 ms at 2k vertices; the frame in <= 2 s at 40k.
"""
from __future__ import annotations

import argparse

from timing import median_s

from rv_parcellation.core.inputs.phantom import make_phantom, phantom_sequence, subdivide_phantom
from rv_parcellation.core.parcellation.geodesics import landmark_distances
from rv_parcellation.core.parcellation.triangle_split import region_area_fractions
from rv_parcellation.core.strain.anatomical_frame import anatomical_frame
from rv_parcellation.core.strain.beat_strain import strain_over_beat
from rv_parcellation.core.strain.surface_strain import mean_strain, strain_between


def figures(phantom, repeats: int) -> None:
    frames, _ = phantom_sequence(phantom, 25)
    f, lm, valve = phantom.faces, phantom.landmarks, phantom.valve_faces
    distances = landmark_distances(frames[0], f, lm).as_columns()
    frame = anatomical_frame(frames[0], f, lm, valve)
    fractions = region_area_fractions(distances, f)

    t_frame = median_s(lambda: anatomical_frame(frames[0], f, lm, valve), repeats)
    t_split = median_s(lambda: region_area_fractions(distances, f), repeats)
    t_pair = median_s(lambda: mean_strain(strain_between(frames[0], frames[10], f, frame), frame, fractions), repeats)
    t_beat_frame = median_s(lambda: strain_over_beat(frames, f, frame, fractions, 0), max(1, repeats // 2)) / 24

    def whole_beat():
        reference = anatomical_frame(frames[0], f, lm, valve)
        strain_over_beat(frames, f, reference, region_area_fractions(distances, f), 0)

    t_beat = median_s(whole_beat, max(1, repeats // 2))
    print(f"{len(phantom.ed_vertices_mm):>6} vertices, {len(f)} faces: frame {1e3 * t_frame:.1f} ms, "
          f"region split {1e3 * t_split:.1f} ms, one further frame (both measures, regional means) "
          f"{1e3 * t_pair:.2f} ms, per frame of a beat (small strain) {1e3 * t_beat_frame:.2f} ms, "
          f"25-frame beat in all {1e3 * t_beat:.0f} ms", flush=True)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--repeats", type=int, default=7)
    args = parser.parse_args()
    print("targets: the frame <= 50 ms and each further frame <= 10 ms at ~2k vertices; the frame <= 2 s at ~40k")
    figures(make_phantom(resolution=42), args.repeats)  # 2,098 vertices
    figures(subdivide_phantom(make_phantom(resolution=46), 2), args.repeats)  # ~40k vertices


if __name__ == "__main__":
    main()

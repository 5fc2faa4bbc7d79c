"""Make the README's figures (tools/readme_figures/*.png) on the generated hard beat, as a user would.

    python tools/make_readme_figures.py

The hard synthetic beat (:func:`rv_parcellation.core.inputs.phantom.hard_beat`: an open two-patch export,
EF about 55%, the base descending, a twist) is written as OBJ frames, then ``rvparc cycle`` and ``rvparc
strain`` run on it; their figures are copied here. Real subjects' figures are not committed (their data has no
licence).
"""
from __future__ import annotations

import shutil
import subprocess
import sys
import tempfile
from pathlib import Path

OUT = Path(__file__).resolve().parent / "readme_figures"
FIGURES = {"cycle/volumes.png": "volumes.png", "cycle/strain.png": "strain_curves.png",
           "cycle/ed_regions.png": "ed_regions.png", "strain/strain.png": "strain_maps.png"}


def main() -> None:
    from rv_parcellation.core.inputs.phantom import hard_beat
    from rv_parcellation.core.io import write_obj

    frames, faces, _, _ = hard_beat(n_frames=20)
    OUT.mkdir(exist_ok=True)
    with tempfile.TemporaryDirectory() as scratch:
        beat = Path(scratch) / "hard beat"
        beat.mkdir()
        for k, frame in enumerate(frames):
            write_obj(beat / f"hard_beat_{k:03d}.obj", frame, faces)
        for command in ("cycle", "strain"):
            subprocess.run([sys.executable, "-m", "rv_parcellation.core.cli", command, str(beat), "--out",
                            str(Path(scratch) / command)], check=True)
        for source, name in FIGURES.items():
            shutil.copyfile(Path(scratch) / source, OUT / name)
            print(OUT / name)


if __name__ == "__main__":
    main()

#!/usr/bin/env python3
"""Recompute the converged references the accuracy tests compare with, into tests/data/accuracy_references.json.

    python tools/make_references.py          # about 2 minutes on 2 cores

The reference of each case is :data:`REFINED_REFERENCE_MESH` (half fTetWild's default edge length, fully
optimised, refined once; within 0.11% of the quarter-edge mesh, benchmarks/bench_accuracy.py). Computing
it is 95% of what the accuracy tests cost, so it is stored, with a fingerprint of the prepared surface:
the tests refuse a stored reference whose surface has changed (run this script again then). fTetWild is
not deterministic: two runs of the reference differ by about 0.01%.
"""
from __future__ import annotations

import json
import sys
from pathlib import Path

TESTS = Path(__file__).resolve().parents[1] / "tests"
sys.path.insert(0, str(TESTS))

from support.accuracy_cases import OUTPUT, accuracy_cases, fingerprint, reference_settings, regional  # noqa: E402

from rv_parcellation.core.parcellation.tetrahedralise import REFINED_REFERENCE_MESH  # noqa: E402


def main() -> int:
    references = {}
    for name, surface in accuracy_cases().items():
        volumes = regional(surface, REFINED_REFERENCE_MESH)
        references[name] = {"fingerprint": fingerprint(surface), "regional_ml": [round(float(x), 6) for x in volumes]}
        print(f"{name}: {references[name]['regional_ml']}", flush=True)
    document = {"settings": reference_settings(), "cases": references}
    OUTPUT.write_text(json.dumps(document, indent=1) + "\n")
    print(f"wrote {OUTPUT}")
    return 0


if __name__ == "__main__":
    sys.exit(main())

"""Remodelling cases: the paper's nine as presets (``presets/remodelling/*.json``, data) and users' own files.

A case file is a JSON object::

    {"name": "apex_circumferential", "kind": "local", "landmark": "apex", "direction": "circumferential",
     "omega_mm": 15, "omega_valves_mm": 7.5, "target_ml": 5, "expected_region": "apical"}

``kind`` is 'local' (``landmark`` one of apex, tricuspid, pulmonary; ``direction`` longitudinal or
circumferential; ``omega_mm`` and ``omega_valves_mm`` the decay lengths) or 'global' (``direction``
longitudinal, circumferential or scaling). The target is ``target_ml`` or ``target_percent`` (of the
enclosed volume). ``expected_region`` (inlet, outflow, apical, or 'proportional' for global cases) is where
the validation expects the volume to go; ``paper`` holds the paper's published figures, if any.
"""
from __future__ import annotations

import json
import math
from dataclasses import dataclass, field
from pathlib import Path

from ..errors import OptionError
from .case_names import PAPER_CASES

__all__ = ["RemodellingCase", "PAPER_CASES", "available_cases", "load_case", "PRESET_DIR"]

PRESET_DIR = Path(__file__).resolve().parents[2] / "presets" / "remodelling"
_LANDMARK_REGION = {"apex": "apical", "tricuspid": "inlet", "pulmonary": "outflow"}


VALVE_WEIGHT = 100.0
"""Default weight of the valve faces' terms in the reconstruction energy (the others 1): the valves are
held rigid against the misfit that an incompatible strain spreads (with weight 1 they stretched by 1–2%).
A case file's ``valve_weight`` overrides it (the paper's is 1)."""


@dataclass(frozen=True)
class RemodellingCase:
    """One prescription (module docstring); lengths in mm, targets in ml or percent."""

    name: str
    kind: str
    direction: str
    landmark: str | None = None
    omega_mm: float = 15.0
    omega_valves_mm: float = 7.5
    target_ml: float | None = None
    target_percent: float | None = None
    expected_region: str = "proportional"
    paper: dict = field(default_factory=dict)
    description: str = ""
    valve_weight: float = VALVE_WEIGHT
    """The reconstruction's weight of the valve faces against 1 for the wall (the paper's is 1)."""


def available_cases() -> list[str]:
    """Names of the shipped presets, the paper's nine first (in its order)."""
    names = {p.stem for p in PRESET_DIR.glob("*.json")}
    return [n for n in PAPER_CASES if n in names] + sorted(names - set(PAPER_CASES))


def _number(data: dict, key: str, source: str, positive: bool = True) -> float | None:
    value = data.get(key)
    if value is None:
        return None
    if isinstance(value, bool) or not isinstance(value, (int, float)) or not math.isfinite(value) or (
            positive and value <= 0):
        raise OptionError(f"{source}: '{key}' is {value!r}: give a {'positive ' if positive else ''}number")
    return float(value)


def _choice(data: dict, key: str, options, source: str) -> str:
    value = data.get(key)
    if value not in options:
        raise OptionError(f"{source}: '{key}' is {value!r}: use one of {', '.join(options)}")
    return value


def case_from_dict(data, source: str = "remodelling case") -> RemodellingCase:
    """Check a case's JSON object and build it.

    Raises
    ------
    OptionError
        A missing or wrong key, named.
    """
    if not isinstance(data, dict):
        raise OptionError(f"{source}: a remodelling case is a JSON object, not {type(data).__name__}")
    kind = _choice(data, "kind", ("local", "global"), source)
    if kind == "local":
        direction = _choice(data, "direction", ("longitudinal", "circumferential"), source)
        landmark = _choice(data, "landmark", tuple(_LANDMARK_REGION), source)
        expected = data.get("expected_region", _LANDMARK_REGION[landmark])
    else:
        direction = _choice(data, "direction", ("longitudinal", "circumferential", "scaling"), source)
        landmark, expected = None, data.get("expected_region", "proportional")
    if expected not in ("inlet", "outflow", "apical", "proportional"):
        raise OptionError(f"{source}: 'expected_region' is {expected!r}: use inlet, outflow, apical or proportional")
    target_ml = _number(data, "target_ml", source, positive=False)
    target_percent = _number(data, "target_percent", source, positive=False)
    if (target_ml is None) == (target_percent is None):
        raise OptionError(f"{source}: give exactly one of 'target_ml' and 'target_percent'")
    name = data.get("name", Path(source).stem)
    return RemodellingCase(name=str(name), kind=kind, direction=direction, landmark=landmark,
                           omega_mm=_number(data, "omega_mm", source) or 15.0,
                           omega_valves_mm=_number(data, "omega_valves_mm", source) or 7.5,
                           target_ml=target_ml, target_percent=target_percent, expected_region=expected,
                           paper=data.get("paper") if isinstance(data.get("paper"), dict) else {},
                           description=str(data.get("description", "")),
                           valve_weight=_number(data, "valve_weight", source) or VALVE_WEIGHT)


def load_case(name_or_path) -> RemodellingCase:
    """A shipped preset by name (:func:`available_cases`), or a case file by path.

    Raises
    ------
    OptionError
        No such preset or file, a file that is not JSON, or a wrong case.

    Examples
    --------
    >>> case = load_case("apex_circumferential")
    >>> case.kind, case.direction, case.landmark, case.target_ml
    ('local', 'circumferential', 'apex', 5.0)
    >>> load_case("no_such_case")
    Traceback (most recent call last):
    ...
    rv_parcellation.core.errors.OptionError: no remodelling preset or case file 'no_such_case': ...
    """
    text = str(name_or_path)
    if text in available_cases():
        path = PRESET_DIR / f"{text}.json"
    else:
        path = Path(text)
        if path.suffix.lower() != ".json" or not path.is_file():
            raise OptionError(f"no remodelling preset or case file {text!r}: the presets are "
                              f"{', '.join(available_cases())}; a case file is a .json path")
    try:
        data = json.loads(path.read_bytes().decode("utf-8-sig"))
    except (UnicodeDecodeError, json.JSONDecodeError, RecursionError) as error:
        raise OptionError(f"{path.name} is not a JSON case file ({str(error)[:100]})") from None
    return case_from_dict(data, path.name)

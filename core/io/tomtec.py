"""TomTec 4D RV-Function OBJ exports: a folder of ``<name>_NNN.obj`` frames, ``<name>_header.txt`` and,
when exported, ``<name>.txt`` (TomTec's own report: EDV, ESV, EF and its volume curve).

What these files say, measured on 84 real exports (healthy controls and tetralogy of Fallot):

- The header's ``# Timestamps`` are the frames' times on the clock of TomTec's volume curve (the report's
  curve, sampled at them, equals our enclosed volume of each frame within 0.02% on all 84). The first is
  written as 0; the list may go on past the frames (the clip's next beat). Frame ``_NNN`` has timestamp
  NNN: an export whose frames start at ``_001`` (asd-1) has its curve 12% off the frames when they take
  the first timestamps, 0.007% when they take their own numbers'.
- The header's end-diastole and end-systole times are on that clock in only some exports (in 11 of 84
  the end-diastole time is a frame's timestamp); in the others they are offset by up to a few hundred ms,
  and the frames they name are up to 25% off TomTec's own ESV.
- TomTec's EDV and ESV are the largest and smallest values of its curve, which is interpolated in time:
  the ESV lies between two frames in most exports, up to 2.2% below the smallest frame's volume.

So ED and ES are the frames nearest to the curve's maximum and minimum when the report is there; else the
header's times when they are frame times; else the largest and smallest volume (:mod:`..sequence`).
"""
from __future__ import annotations

import re
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from ..errors import counted, listed
from .mesh_data import MeshFileError
from .ucd import _header, _number

__all__ = ["TomtecReport", "TomtecFolder", "find_tomtec_folder", "read_tomtec_report"]

_FRAME = re.compile(r"^(?P<name>.*)_(?P<number>[0-9]+)\.obj$", re.IGNORECASE)
MAX_REPORT_BYTES = 4 << 20
"""A report larger than this is not a TomTec report (they are about 10 kB); it is left unread."""


@dataclass(frozen=True)
class TomtecReport:
    """TomTec's own figures for a beat, from ``<name>.txt``.

    Attributes
    ----------
    edv_ml, esv_ml : float
        TomTec's end-diastolic and end-systolic volumes (ml).
    ef_percent : float
        TomTec's ejection fraction (%).
    curve_times_ms, curve_volumes_ml : (c,) float64 arrays or None
        TomTec's global volume curve (ms on the frames' clock, ml), when the report has one.
    """

    edv_ml: float
    esv_ml: float
    ef_percent: float
    curve_times_ms: np.ndarray | None = None
    curve_volumes_ml: np.ndarray | None = None

    def extreme_time_ms(self, largest: bool, within_ms: tuple[float, float] | None = None) -> float | None:
        """Where TomTec's curve peaks (``largest``: its end-diastole) or is lowest (its end-systole), on the
        frames' clock (ms), looking only within ``within_ms`` (the frames' span: the curve may run on past
        the last frame); None without a curve or without a sample there."""
        if self.curve_times_ms is None:
            return None
        t, v = self.curve_times_ms, self.curve_volumes_ml
        inside = np.ones(len(t), dtype=bool) if within_ms is None else (t >= within_ms[0]) & (t <= within_ms[1])
        if not inside.any():
            return None
        k = np.flatnonzero(inside)[(np.argmax if largest else np.argmin)(v[inside])]
        return float(t[k])

    @property
    def ed_time_ms(self) -> float | None:
        """Where TomTec's whole curve peaks (its end-diastole on the frames' clock), or None without a curve."""
        return self.extreme_time_ms(True)

    @property
    def es_time_ms(self) -> float | None:
        """Where TomTec's whole curve is lowest (its end-systole on the frames' clock), or None without a curve."""
        return self.extreme_time_ms(False)

    def curve_at(self, time_ms: float | None) -> float | None:
        """TomTec's curve at a time (ml, linear between its samples), or None without a curve or time."""
        if self.curve_times_ms is None or time_ms is None:
            return None
        return float(np.interp(time_ms, self.curve_times_ms, self.curve_volumes_ml))

    def to_json(self) -> str:
        """The report as JSON text (its curve included), to keep with a beat imported into Blender;
        :meth:`from_json` reads it back."""
        import json

        curve = None if self.curve_times_ms is None else [self.curve_times_ms.tolist(), self.curve_volumes_ml.tolist()]
        return json.dumps({"edv_ml": self.edv_ml, "esv_ml": self.esv_ml, "ef_percent": self.ef_percent, "curve": curve})

    @staticmethod
    def from_json(text: str) -> "TomtecReport | None":
        """The report :meth:`to_json` wrote; None for empty text (a beat without one). MeshFileError for
        anything else that is not such a report (a hand-edited property, say)."""
        import json

        if not text:
            return None
        try:
            d = json.loads(text)
            curve = d["curve"]
            times, volumes = (None, None) if curve is None else (np.asarray(c, dtype=np.float64) for c in curve)
            report = TomtecReport(float(d["edv_ml"]), float(d["esv_ml"]), float(d["ef_percent"]), times, volumes)
        except (ValueError, TypeError, KeyError) as error:
            raise MeshFileError("the beat's TomTec report", f"not a stored TomTec report ({error}); import the "
                                "export again") from None
        if times is not None and (times.shape != volumes.shape or times.ndim != 1):
            raise MeshFileError("the beat's TomTec report", "its curve's times and volumes differ in length; "
                                "import the export again")
        return report

    def as_dict(self) -> dict:
        """EDV, ESV (ml) and EF (%), and the ED and ES times of the curve (ms; None without one)."""
        return {"edv_ml": self.edv_ml, "esv_ml": self.esv_ml, "ef_percent": self.ef_percent,
                "curve_ed_time_ms": self.ed_time_ms, "curve_es_time_ms": self.es_time_ms}


@dataclass(frozen=True)
class TomtecFolder:
    """A folder recognised as a TomTec OBJ export.

    Attributes
    ----------
    frames : list of Path
        The ``<name>_NNN.obj`` frames, in the order of NNN.
    times_ms : (F,) float64 array
        The frames' timestamps (the header's timestamp NNN for frame ``_NNN``).
    header_ed_ms, header_es_ms : float or None
        The header's end-diastole and end-systole times as written.
    report : TomtecReport or None
        TomTec's figures, when ``<name>.txt`` is there and readable.
    notes : list of str
        What was read and decided, for the report ('warning: ...' for a report that could not be read).
    """

    frames: list[Path]
    times_ms: np.ndarray
    header_ed_ms: float | None
    header_es_ms: float | None
    report: TomtecReport | None
    notes: list[str]

    def ed_es_times(self) -> tuple[float | None, float | None, list[str]]:
        """The ED and ES times on the frames' clock (ms; None: choose by volume) and why (report lines).

        TomTec's curve's peak and trough when the report has a curve; else the header's times when both
        are frame times; else None (see the module docstring).
        """
        header = [t for t in (self.header_ed_ms, self.header_es_ms) if t is not None]
        said = f"the header's end-diastole and end-systole times ({', '.join(f'{t:g}' for t in header)} ms)"
        on_clock = len(header) == 2 and all(np.min(np.abs(self.times_ms - t)) <= 0.5 for t in header)
        half_step = 0.5 * float(np.median(np.diff(self.times_ms))) if len(self.times_ms) > 1 else 0.0
        span = (float(self.times_ms[0]) - half_step, float(self.times_ms[-1]) + half_step)
        ed, es = (None, None) if self.report is None else (self.report.extreme_time_ms(True, span),
                                                            self.report.extreme_time_ms(False, span))
        if ed is not None and es is not None:
            lines = [f"ED and ES: the frames nearest the peak ({ed:g} ms) and the trough ({es:g} ms) of TomTec's "
                     "volume curve" + ("" if self.report.ed_time_ms == ed and self.report.es_time_ms == es else
                                       " over the frames' times (the curve runs on past them)")]
            if header and not (on_clock and np.allclose(header, [ed, es], atol=0.5)):
                lines.append(f"{said} are not used: in TomTec's OBJ exports they are often on another clock than "
                             "the frames' timestamps")
            return ed, es, lines
        if on_clock:
            return self.header_ed_ms, self.header_es_ms, []
        if not header:
            return None, None, []
        return None, None, [f"{said} are not frame times (in TomTec's OBJ exports they are often on another clock "
                            "than the timestamps): ED and ES are taken by volume; give --ed/--es to choose"]


def _numbers(line: str) -> np.ndarray:
    """The numbers of a comma-separated curve line after its label (empty cells skipped)."""
    return np.array([float(x) for x in line.split(",")[1:] if x.strip()], dtype=np.float64)


def read_tomtec_report(path) -> TomtecReport:
    """Read TomTec's report ``<name>.txt``: its global EDV, ESV and EF, and its global volume curve.

    Parameters
    ----------
    path : str or Path
        The report.

    Returns
    -------
    TomtecReport

    Raises
    ------
    MeshFileError
        The file lacks EDV, ESV or EF, or a number or the curve cannot be read.
    OSError
        The file cannot be opened.
    """
    path = Path(path)
    if path.stat().st_size > MAX_REPORT_BYTES:
        raise MeshFileError(path.name, f"is larger than {MAX_REPORT_BYTES >> 20} MiB: not a TomTec report")
    text = path.read_bytes().decode("latin-1")
    values = {}
    for key in ("EDV", "ESV", "EF"):
        match = re.search(rf"^\s*{key}\s*,\s*([^,\s]+)", text, re.MULTILINE)
        try:
            values[key] = float(match[1]) if match else None
        except ValueError:
            values[key] = None
        if values[key] is None or not np.isfinite(values[key]):
            raise MeshFileError(path.name, f"has no readable '{key},<number>,...' line: not a TomTec report")
    times = volumes = None
    lines = text.splitlines()
    time_line = next((line for line in lines if line.lstrip().lower().startswith("time [")), None)
    volume_line = next((line for line in lines if line.strip().lower().startswith("segment global")), None)
    if time_line is not None and volume_line is not None:
        try:
            times, volumes = _numbers(time_line), _numbers(volume_line)
        except ValueError:
            raise MeshFileError(path.name, "its volume curve holds a value that is not a number") from None
        usable = (len(times) == len(volumes) and len(times) >= 2 and np.all(np.isfinite(times))
                  and np.all(np.isfinite(volumes)) and np.all(np.diff(times) > 0))
        if not usable:
            raise MeshFileError(path.name, f"its volume curve has {len(times)} times and {len(volumes)} volumes, "
                                           "not increasing times with one volume each")
    return TomtecReport(values["EDV"], values["ESV"], values["EF"], times, volumes)


def find_tomtec_folder(folder) -> TomtecFolder | None:
    """The TomTec OBJ export in ``folder``, or None when it holds no ``*_header.txt``.

    Parameters
    ----------
    folder : str or Path
        A folder of frames.

    Returns
    -------
    TomtecFolder or None

    Raises
    ------
    MeshFileError
        More than one header, no ``<name>_NNN.obj`` frame beside it, two frames with one number, fewer
        timestamps than frames, or a header time that is not a number.
    """
    folder = Path(folder)
    headers = sorted(p for p in folder.iterdir() if p.is_file() and p.name.lower().endswith("_header.txt"))
    if not headers:
        return None
    if len(headers) > 1:
        raise MeshFileError(folder.name, f"holds {len(headers)} '*_header.txt' files ({headers[0].name}, "
                                         f"{headers[1].name}): keep one TomTec export per folder")
    header_path = headers[0]
    name = header_path.name[: -len("_header.txt")]
    numbered = {}
    for path in folder.iterdir():
        match = _FRAME.match(path.name)
        if path.is_file() and match and match["name"] == name:
            number = int(match["number"])
            if number in numbered:
                raise MeshFileError(folder.name, f"holds two frames numbered {number}: {numbered[number].name} and "
                                                 f"{path.name}; keep one")
            numbered[number] = path
    if not numbered:
        raise MeshFileError(folder.name, f"has {header_path.name} but no '{name}_NNN.obj' frame: put the header "
                                         "beside the frames it describes")
    numbers = sorted(numbered)
    frames = [numbered[k] for k in numbers]
    header, times = _header(header_path.read_bytes().decode("latin-1"), header_path.name)
    if len(times) <= numbers[-1]:
        raise MeshFileError(header_path.name, f"lists {len(times)} timestamps but the frames run to number "
                                              f"{numbers[-1]} ({frames[-1].name}): re-export the sequence, or remove "
                                              "the header to order the frames by name")
    notes = [f"TomTec export: {len(frames)} frames {frames[0].name} ... {frames[-1].name}, times from "
             f"{header_path.name}" + (f" (timestamps {numbers[0]}..{numbers[-1]} of its {len(times)}: the frames' "
                                      "numbers)" if len(times) != len(frames) else "")]
    missing = sorted(set(range(numbers[0], numbers[-1] + 1)) - set(numbers))
    if missing:  # the beat's frames are counted by position: past a gap, frame numbers and file numbers part
        first, width = missing[0] - numbers[0], len(_FRAME.match(frames[0].name)["number"])
        notes.append(f"warning: {counted(len(missing), 'frame', 'frames')} missing from the numbering "
                     f"({listed([f'{name}_{k:0{width}d}.obj' for k in missing])}): the beat's frames are counted "
                     f"as they come, each at its own timestamp, so its frame numbers no longer follow the files' "
                     f"from frame {first} on (frame {first} is {frames[first].name}); re-export the sequence if a "
                     "frame was lost")
    report = None
    report_path = folder / f"{name}.txt"
    if report_path.is_file():
        try:
            report = read_tomtec_report(report_path)
            notes.append(f"TomTec's report {report_path.name}: EDV {report.edv_ml:g} ml, ESV {report.esv_ml:g} ml, "
                         f"EF {report.ef_percent:g}%")
        except (MeshFileError, OSError) as error:
            notes.append(f"warning: TomTec's report {report_path.name} is not used: {error}")
    return TomtecFolder(frames, times[numbers], _number(header, "Enddiastole time", header_path.name),
                        _number(header, "Endsystole time", header_path.name), report, notes)

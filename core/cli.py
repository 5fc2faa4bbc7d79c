"""Command line: ``rvparc`` parcellate, cycle, strain, remodel, validate, compare, remesh, reproducibility, batch, demo.

Exit status: 0 success; 2 bad input or options (one line on stderr, no traceback); 3 a batch in which
some subjects failed (the others finished); 1 a bug in rv-parcellation (one line on stderr, the
traceback in ``rvparc_error.log`` in the output folder or the temporary folder, or on stderr with
``--debug``); 130 interrupted. The numerical modules are imported only by the command that needs them,
so ``--help`` and argument errors are quick.
"""
from __future__ import annotations

import argparse
import contextlib
import datetime
import os
import sys
import tempfile
import traceback
from pathlib import Path

from .errors import RVParcellationError, counted

ERROR_LOG = "rvparc_error.log"


def _parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(
        prog="rvparc",
        description="Volumetric parcellation of the right ventricle into inlet, outflow (RVOT) and apical "
                    "regions: regional volumes (ml) and ejection fractions (%).")
    parser.add_argument("--debug", action="store_true", help="on an internal error, print the traceback")
    commands = parser.add_subparsers(dest="command", required=True, metavar="COMMAND")
    _add_parcellate(commands)
    _add_template(commands)
    _add_cycle(commands)
    _add_strain(commands)
    _add_remodel(commands)
    _add_validate(commands)
    _add_compare(commands)
    _add_remesh(commands)
    _add_reproducibility(commands)
    _add_batch(commands)
    _add_demo(commands)
    return parser


def _add_parcellate(commands) -> None:
    p = commands.add_parser(
        "parcellate", help="parcellate a surface (VTK, OBJ, PLY, STL, UCD), an ED/ES pair or a TomTec zip",
        description="Parcellate an RV endocardial surface in mm. With ES_MESH (same mesh tracked to end-systole) "
                    "or a TomTec *.UCD.data.zip (ED and ES frames from its header) it also gives regional EF.")
    p.add_argument("mesh", type=Path, help="ED surface, or a TomTec *.UCD.data.zip")
    p.add_argument("es_mesh", type=Path, nargs="?", help="ES surface in vertex correspondence with MESH")
    p.add_argument("--landmarks", default="auto", metavar="FILE|auto|tomtec",
                   help="landmark JSON file, 'tomtec' (938-vertex TomTec topology) or 'auto' (default: two open "
                        "valve holes are detected; a surface with a preset's topology, e.g. TomTec's, uses that "
                        "preset)")
    p.add_argument("--ed", type=int, metavar="N", help="ED frame of a TomTec zip (0-based; default: its header)")
    p.add_argument("--es", type=int, metavar="N", help="ES frame of a TomTec zip (0-based; default: its header)")
    p.add_argument("--distances", choices=("geodesic", "heat"), default="geodesic",
                   help="surface distances: exact geodesics (the method, default) or the heat method (the paper's "
                        "smooth alternative)")
    p.add_argument("--template", type=Path, metavar="TEMPLATE.vtk",
                   help="the template partition instead: a template's distances (rvparc template) carried by vertex "
                        "correspondence to a surface of the template's topology, or to any other surface after a "
                        "registration (rotation, translation and scale by its landmarks, refined by closest points)")
    _add_output_options(p)


def _add_template(commands) -> None:
    t = commands.add_parser(
        "template", help="a template of surfaces in correspondence: Procrustes mean shape with its distances",
        description="Build the template of the registration approach: the generalised Procrustes mean (rotation, "
                    "translation, scale) of surfaces in vertex correspondence (files, a folder or a TomTec zip, as "
                    "for cycle), with the surface distances to its landmarks. Writes template.vtk (d_t_mm, d_p_mm, "
                    "d_a_mm as point data) for 'parcellate --template'.")
    t.add_argument("inputs", nargs="+", metavar="INPUT")
    t.add_argument("--landmarks", default="auto", metavar="FILE|auto|tomtec", help="as for parcellate")
    _add_output_options(t, required=True)


def _add_cycle(commands) -> None:
    c = commands.add_parser(
        "cycle", help="parcellate every frame of a beat: regional volume curves and EF",
        description="Parcellate every frame of a tracked sequence on the ED volume mesh carried to each frame: "
                    "volumes.csv (one row per frame), volumes.png (the curves), the ED and ES region pictures and "
                    "result.json (frames, ED, ES, regional and total EF, warnings, timings).")
    c.add_argument("inputs", nargs="+", metavar="INPUT",
                   help="a TomTec *.UCD.data.zip, a folder of frame files, a glob pattern or files (VTK, OBJ, PLY, "
                        "STL, UCD), taken in natural order of their names (frame_2 before frame_10)")
    c.add_argument("--landmarks", default="auto", metavar="FILE|auto|tomtec", help="as for parcellate")
    c.add_argument("--ed", type=int, metavar="N", help="ED frame (0-based; default: the header, else largest volume)")
    c.add_argument("--es", type=int, metavar="N", help="ES frame (0-based; default: the header, else smallest volume)")
    c.add_argument("--check-convergence", action="store_true",
                   help="also parcellate the ED frame on a mesh of half the edge length and report the change")
    _add_mesh_options(c)
    _add_output_options(c, required=True)


def _add_strain(commands) -> None:
    s = commands.add_parser(
        "strain", help="strain of one frame against another: regional means, per-face maps, the anatomical frame",
        description="Strain of DEFORMED against REFERENCE (two surfaces in vertex correspondence), or of two frames "
                    "of a sequence (default: ES against ED). Writes strain.json (regional mean longitudinal, "
                    "circumferential, shear and area strain, small U - I and Green-Lagrange, dimensionless; the "
                    "global axis), strain.vtk (u, l, c, n and every strain component on the reference surface) and "
                    "strain.png (the surface coloured by circumferential and longitudinal strain).")
    s.add_argument("inputs", nargs="+", metavar="INPUT",
                   help="REFERENCE DEFORMED (two surface files), or a TomTec *.UCD.data.zip, a folder of frames, a "
                        "glob pattern or frame files as for cycle")
    s.add_argument("--landmarks", default="auto", metavar="FILE|auto|tomtec",
                   help="as for parcellate (found on the reference frame)")
    s.add_argument("--reference", type=int, metavar="N",
                   help="reference frame (0-based; default: the first of two files, else ED)")
    s.add_argument("--deformed", type=int, metavar="N",
                   help="deformed frame (0-based; default: the second of two files, else ES)")
    _add_output_options(s)


def _add_remodel(commands) -> None:
    r = commands.add_parser(
        "remodel", help="a synthetic remodelled ventricle: prescribed strain until the volume grows by a target",
        description="Remodel a closed RV surface by one of the paper's nine cases (or a case file): a local "
                    "longitudinal or circumferential stretch near the apex, the tricuspid or the pulmonary valve, "
                    "grown until the enclosed volume rises by the target, or a global affine stretch. Writes the "
                    "remodelled surface (same vertices and faces, the input's format), remodelled.vtk (the imposed "
                    "strain as cell data) and remodel.json (lambda, volumes, iterations, reconstruction energy).")
    r.add_argument("mesh", type=Path, help="the reference surface (VTK, OBJ, PLY, STL, UCD)")
    r.add_argument("--preset", required=True, metavar="NAME|FILE.json",
                   help="a case: apex_circumferential, apex_longitudinal, inlet_..., rvot_..., global_longitudinal, "
                        "global_circumferential, global_scaling, or a case file")
    target = r.add_mutually_exclusive_group()
    target.add_argument("--target-ml", type=_finite("volume change in ml", -1000, 1000), metavar="X",
                        help="volume change (ml; default the case's)")
    target.add_argument("--target-percent", type=_finite("volume change in %", -100, 100), metavar="X",
                        help="volume change (%% of the volume)")
    r.add_argument("--method", choices=("log", "linear"), default="log",
                   help="reconstruction: log-domain frames (rotations, default) or linear (can shrink)")
    r.add_argument("--landmarks", default="auto", metavar="FILE|auto|tomtec", help="as for parcellate")
    _add_output_options(r, required=True)


def _add_validate(commands) -> None:
    v = commands.add_parser(
        "validate", help="the paper's validation: nine remodelling cases, strain reconstruction and accuracy tables",
        description="Remodel each mesh by each case, parcellate the result on its own and write the paper's two "
                    "tables (strain reconstruction error, parcellation accuracy) as validation.json, validation.csv "
                    "and validation.md, with the paper's published figures beside ours; with several meshes, the "
                    "means.")
    v.add_argument("meshes", type=Path, nargs="+", metavar="MESH")
    v.add_argument("--landmarks", default="auto", metavar="FILE|auto|tomtec", help="as for parcellate")
    v.add_argument("--cases", default="all", metavar="all|NAME,...", help="the cases (default: the paper's nine)")
    v.add_argument("--method", choices=("log", "linear"), default="log", help="as for remodel")
    v.add_argument("--local-target-ml", type=_finite("volume change in ml", 0, 1000, positive=True), metavar="X",
                   help="target of the local cases (ml; default the paper's 5 ml, out of reach of small ventricles)")
    v.add_argument("--remesh", type=float, metavar="EDGE_MM",
                   help="remesh each remodelled surface to edges of EDGE_MM mm before parcellating it, as the paper's "
                        "main table (landmarks and, for the registration column, the reference's distances carried "
                        "by closest point)")
    v.add_argument("-j", "--jobs", type=int, default=1, metavar="N",
                   help="meshes in parallel (local processes); one mesh: its cases in parallel")
    _add_output_options(v, required=True)


def _add_compare(commands) -> None:
    k = commands.add_parser(
        "compare", help="shape differences of two surfaces of one RV: volume, Dice, distances, regions",
        description="Compare surface B against surface A (two acquisitions, readings or meshings of one RV): "
                    "enclosed volumes, Dice of the volumes, node-to-node (same topology) and node-to-surface "
                    "distances, regional volumes of both, and how far the regions' meeting point moved. Writes "
                    "compare.json, compare.vtk (A with its distance to B) and compare.png.")
    k.add_argument("mesh_a", type=Path, metavar="A")
    k.add_argument("mesh_b", type=Path, metavar="B", nargs="?",
                   help="the second surface (default with --remesh: A itself, the paper's remeshing experiment)")
    k.add_argument("--landmarks", default="auto", metavar="FILE|auto|tomtec", help="as for parcellate (for both)")
    k.add_argument("--align", action="store_true",
                   help="move B rigidly onto A by the apex and valve centres first (two acquisitions)")
    k.add_argument("--remesh", type=float, metavar="EDGE_MM",
                   help="remesh B isotropically to edges of EDGE_MM mm first (its landmarks carried by closest point): "
                        "'compare A --remesh 2' is the paper's remeshing test")
    k.add_argument("--es-a", type=Path, metavar="ES_A", help="A's ES surface, to compare the regional EF too")
    k.add_argument("--es-b", type=Path, metavar="ES_B", help="B's ES surface (a TomTec zip brings its own ES frame)")
    _add_output_options(k)


def _add_remesh(commands) -> None:
    m = commands.add_parser(
        "remesh", help="remesh a surface isotropically and compare its regional volumes (the paper's remeshing test)",
        description="Remesh a surface (open valve rims kept) to edges of each EDGE_MM, carry its landmarks by closest "
                    "point, parcellate original and remeshed surfaces and write the regional volumes and their "
                    "differences (remesh.json, remesh.csv, remesh.md with the paper's figures beside ours), each "
                    "remeshed surface (the input's format and VTK) and its landmarks file.")
    m.add_argument("mesh", type=Path, help="the surface (VTK, OBJ, PLY, STL, UCD)")
    m.add_argument("--edge-mm", type=float, nargs="+", required=True, metavar="EDGE_MM",
                   help="target edge lengths (mm), one remeshing each")
    m.add_argument("--iterations", type=int, default=8, metavar="N", help="remeshing iterations (default 8)")
    m.add_argument("--landmarks", default="auto", metavar="FILE|auto|tomtec", help="as for parcellate")
    _add_output_options(m, required=True)


def _add_reproducibility(commands) -> None:
    q = commands.add_parser(
        "reproducibility", help="pairs of readings of the same subjects: the paper's reproducibility tables",
        description="Compare the two readings of each subject of a manifest (CSV: subject, a, b, and optionally "
                    "es_a, es_b for the EF, landmarks) and write reproducibility.csv (one row per pair) and "
                    "reproducibility.md (mean errors of total volume, Dice, node-to-node and node-to-surface "
                    "distances, and of each region's ED volume and EF, with the mean values).")
    q.add_argument("manifest", type=Path, metavar="MANIFEST.csv")
    q.add_argument("--align", action="store_true",
                   help="move reading B rigidly onto A by the apex and valve centres first (test/retest acquisitions)")
    _add_output_options(q)


def _add_batch(commands) -> None:
    b = commands.add_parser(
        "batch", help="run the whole beat for every subject of a cohort (resumable, parallel)",
        description="Run 'cycle' for every subject of a manifest (CSV: subject, input, landmarks, ed, es) or a "
                    "folder (one subject per TomTec zip or sub-folder of frames) into OUT/subjects/<subject>/, and "
                    "write cohort_volumes.csv, cohort_summary.csv and cohort_ef.png. A second run skips the subjects "
                    "whose inputs and options are unchanged. Exit status 3 when some subjects failed (their one-line "
                    "errors are in cohort_summary.csv).")
    b.add_argument("cohort", type=Path, metavar="MANIFEST.csv|FOLDER")
    b.add_argument("--landmarks", default="auto", metavar="FILE|auto|tomtec",
                   help="for a folder cohort (a manifest names them per subject)")
    b.add_argument("-j", "--jobs", type=int, default=1, metavar="N", help="subjects in parallel (local processes)")
    b.add_argument("--dask", metavar="ADDRESS", help="run the subjects on this Dask scheduler (tcp://HOST:PORT)")
    b.add_argument("--force", action="store_true", help="redo subjects whose results are up to date")
    b.add_argument("--out", type=Path, metavar="DIR", required=True, help="the cohort's output folder")
    _add_mesh_options(b)


def _add_demo(commands) -> None:
    d = commands.add_parser("demo", help="run the whole method on a generated phantom ventricle (no data needed)",
                            description="Parcellate the built-in phantom RV at ED and ES and print the table.")
    _add_output_options(d)


def _finite(what: str, low: float, high: float, positive: bool = False):
    """An argparse type: a number within (low, high) (exit 2 with one line otherwise)."""
    def parse(text: str) -> float:
        try:
            value = float(text)
        except ValueError:
            raise argparse.ArgumentTypeError(f"{text!r} is not a number") from None
        if not (low < value < high) or (positive and value <= 0) or value == 0:
            raise argparse.ArgumentTypeError(f"{text} is not a {what} (give a number from {low:g} to {high:g}, not 0)")
        return value
    return parse


def _add_output_options(p: argparse.ArgumentParser, required: bool = False) -> None:
    p.add_argument("--out", type=Path, metavar="DIR", required=required, help="write the results here")
    p.add_argument("--overwrite", action="store_true", help="replace result files already in DIR")
    p.add_argument("--allow-large", action="store_true",
                   help="work on a surface past the size limit (refused otherwise, with its time and memory estimate: "
                        "remesh it coarser or use the heat method instead)")


def _add_mesh_options(p: argparse.ArgumentParser) -> None:
    from .parcellation.mesh_settings import BEAT_MESH  # light: no numpy

    p.add_argument("--edge-length", type=float, metavar="F", default=BEAT_MESH.edge_length_fraction,
                   help="fTetWild's edge length for the ED volume mesh, as a fraction of the surface's bounding-box "
                        f"diagonal (default {BEAT_MESH.edge_length_fraction:g}); the mesh is then refined until the "
                        "estimated regional error is below 0.2%%")


def _mesh_settings(args):
    from .errors import OptionError
    from .parcellation.mesh_settings import beat_mesh

    try:
        return beat_mesh(args.edge_length)
    except OptionError as error:
        raise OptionError(f"--edge-length: {error}") from None


def _progress(message: str) -> None:
    print(message, file=sys.stderr, flush=True)


def _output_folder(args, names: list[str]):
    """The output folder of a run, checked before any work: a context that discards it on failure (it
    gives None without --out)."""
    from .outputs.output_folder import OutputFolder

    if args.out is None:
        return contextlib.nullcontext()
    return OutputFolder(args.out, names, args.overwrite, progress=_progress)


def _parcellate_command(args) -> str:
    from .jobs.parcellate_job import REGIONS_NOTE, run_parcellate_files
    from .outputs.results import output_names

    pair = args.es_mesh is not None or args.mesh.name.lower().endswith(".zip")
    with _output_folder(args, output_names(["ed", "es"] if pair else ["ed"])) as folder:
        job = run_parcellate_files(args.mesh, args.es_mesh, folder.staging if folder else None, args.landmarks,
                                   args.ed, args.es, args.distances, args.template, _progress)
        if folder is None:
            return job.table
        written = folder.commit()
    return job.table + _wrote(written, folder) + f" ({REGIONS_NOTE})"


def _demo_command(args) -> str:
    from .jobs.parcellate_job import REGIONS_NOTE, run_demo
    from .outputs.results import output_names

    with _output_folder(args, output_names(["ed", "es"])) as folder:
        job = run_demo(folder.staging if folder else None, _progress)
        if folder is None:
            return job.table
        written = folder.commit()
    return job.table + _wrote(written, folder) + f" ({REGIONS_NOTE})"


def _cycle_command(args) -> str:
    from .jobs.cycle_job import CYCLE_OUTPUTS, format_cycle_table, run_cycle

    settings = _mesh_settings(args)
    with _output_folder(args, CYCLE_OUTPUTS) as folder:
        job = run_cycle(args.inputs if len(args.inputs) > 1 else args.inputs[0], folder.staging,
                        args.landmarks, args.ed, args.es, settings, args.check_convergence, _progress)
        written = folder.commit()
    return format_cycle_table(job.cycle) + _wrote(written, folder, "volumes.png", "the curves")


def _wrote(written: list, folder, picture: str | None = None, what: str = "") -> str:
    """The last line of a run, after a line break: how many files went where, and what the plot shows if it
    was drawn."""
    shown = f" ({picture}: {what})" if picture and any(p.name == picture for p in written) else ""
    return f"\nwrote {counted(len(written), 'file', 'files')} to {folder.target}{shown}"


def _strain_command(args) -> str:
    from .jobs.strain_job import STRAIN_OUTPUTS, format_strain_table, run_strain

    with _output_folder(args, STRAIN_OUTPUTS) as folder:
        job = run_strain(args.inputs if len(args.inputs) > 1 else args.inputs[0],
                         folder.staging if folder else None, args.landmarks, args.reference, args.deformed, _progress)
        if folder is None:
            return format_strain_table(job)
        written = folder.commit()
    return format_strain_table(job) + _wrote(written, folder, "strain.png",
                                             "circumferential and longitudinal strain maps")


def _remodel_command(args) -> str:
    from .jobs.remodel_job import REMODEL_OUTPUTS, _surface_name, run_remodel

    with _output_folder(args, REMODEL_OUTPUTS + [_surface_name(args.mesh)]) as folder:
        job = run_remodel(args.mesh, args.preset, folder.staging, args.landmarks, args.target_ml, args.target_percent,
                          args.method, _progress)
        written = folder.commit()
    d = job.document
    return (f"{d['subject']}: {d['case']}: volume {d['volume_before_ml']:.2f} -> {d['volume_after_ml']:.2f} ml "
            f"(lambda {d['lambda']:.4f}, {d['iterations']} reconstructions, {d['seconds']:.1f} s)"
            + _wrote(written, folder))


def _validate_command(args) -> str:
    from .errors import OptionError
    from .jobs.remodel_job import VALIDATION_OUTPUTS, run_validation

    if args.jobs < 1:
        raise OptionError(f"-j {args.jobs}: give 1 or more worker processes")
    with _output_folder(args, VALIDATION_OUTPUTS) as folder:
        job = run_validation(args.meshes, folder.staging, args.landmarks, args.cases, args.method,
                             args.local_target_ml, _progress, args.remesh, args.jobs)
        written = folder.commit()
    return job.markdown + _wrote(written, folder)


def _template_command(args) -> str:
    from .jobs.parcellate_job import run_template

    with _output_folder(args, ["template.vtk"]) as folder:
        job = run_template(args.inputs if len(args.inputs) > 1 else args.inputs[0], folder.staging, args.landmarks,
                           _progress)
        written = folder.commit()
    return (f"template of {len(job.sequence.frames_mm)} surfaces ({len(job.template.vertices_mm)} vertices, "
            f"Procrustes mean in {job.template.iterations} iterations)" + _wrote(written, folder))


def _compare_command(args) -> str:
    from .jobs.compare_job import COMPARE_OUTPUTS, format_compare, run_compare

    with _output_folder(args, COMPARE_OUTPUTS) as folder:
        job = run_compare(args.mesh_a, args.mesh_b, folder.staging if folder else None, args.landmarks, _progress,
                          args.align, args.remesh, args.es_a, args.es_b)
        if folder is None:
            return format_compare(job)
        written = folder.commit()
    return format_compare(job) + _wrote(written, folder, "compare.png", "distance to B")


def _remesh_command(args) -> str:
    from .jobs.remesh_job import remesh_outputs, run_remesh

    with _output_folder(args, remesh_outputs(args.mesh, args.edge_mm)) as folder:
        job = run_remesh(args.mesh, args.edge_mm, folder.staging, args.landmarks, args.iterations, _progress)
        written = folder.commit()
    return job.markdown + _wrote(written, folder)


def _reproducibility_command(args) -> str:
    from .jobs.reproducibility_job import REPRODUCIBILITY_OUTPUTS, run_reproducibility

    with _output_folder(args, REPRODUCIBILITY_OUTPUTS) as folder:
        job = run_reproducibility(args.manifest, folder.staging if folder else None, _progress, args.align)
        if folder is None:
            return job.markdown
        written = folder.commit()
    return job.markdown + _wrote(written, folder)


def _batch_command(args) -> str:
    from .errors import OptionError
    from .jobs.batch import check_cohort_folder, read_manifest, run_batch, tasks_from_folder

    if args.jobs < 1:
        raise OptionError(f"-j {args.jobs}: give 1 or more worker processes")
    settings = _mesh_settings(args)  # the options checked before the cohort is read
    if args.cohort.is_dir():
        tasks = tasks_from_folder(args.cohort, args.landmarks)
    elif args.cohort.is_file():
        tasks = read_manifest(args.cohort)
    else:
        raise FileNotFoundError(2, "does not exist: give a manifest (CSV) or a folder of subjects", str(args.cohort))
    check_cohort_folder(args.out)  # before the progress bar is shown
    bar = _progress_bar(len(tasks))

    def progress(outcome, finished, total):
        bar.update(1)
        if outcome.status == "failed":
            bar.write(f"{outcome.subject}: failed: {outcome.message}", file=sys.stderr)

    with bar:
        result = run_batch(tasks, args.out, args.jobs, args.dask, args.force, settings, progress,
                           lambda line: bar.write(line, file=sys.stderr))
    counts = {s: sum(o.status == s for o in result.outcomes) for s in ("done", "skipped", "failed")}
    text = (f"{len(tasks)} subjects: {counts['done']} done, {counts['skipped']} up to date, {counts['failed']} "
            f"failed; cohort tables in {args.out} ({', '.join(sorted(f.name for f in result.files))})")
    return text, 3 if counts["failed"] else 0  # 3: some subjects failed


def _progress_bar(total: int):
    """A tqdm progress bar with ETA on stderr (a plain counter when tqdm is missing)."""
    try:
        from tqdm import tqdm
    except ImportError:
        class Counter(contextlib.nullcontext):
            done = 0

            def update(self, n):
                self.done += n
                print(f"{self.done}/{total} subjects", file=sys.stderr, flush=True)

            def write(self, text, file=None):
                print(text, file=file or sys.stderr, flush=True)

        return Counter()
    return tqdm(total=total, unit="subject", file=sys.stderr, dynamic_ncols=True)


def _one_line(error: BaseException) -> str:
    return " ".join(str(error).split()) or type(error).__name__


def _os_error_line(error: OSError) -> str:
    """'PATH: what happened' for a file error (the path is always named)."""
    what = error.strerror or _one_line(error)
    return f"{error.filename}: {what}" if error.filename else what


def _write_error_log(out: Path | None) -> Path | None:
    """Write the traceback being handled to ``out/rvparc_error.log`` (else a temporary file); its path."""
    text = (f"rvparc {datetime.datetime.now().isoformat(timespec='seconds')} {' '.join(sys.argv)}\n"
            f"{traceback.format_exc()}")
    folders = ([out] if out is not None else []) + [Path(tempfile.gettempdir())]
    for folder in folders:
        try:
            folder.mkdir(parents=True, exist_ok=True)
            handle, name = tempfile.mkstemp(prefix="rvparc_error_", suffix=".log", dir=folder)
            with os.fdopen(handle, "w", encoding="utf-8") as log:
                log.write(text)
            if folder is out:  # a fixed name in the output folder (a link of that name is replaced, not followed)
                os.replace(name, out / ERROR_LOG)
                return out / ERROR_LOG
            return Path(name)
        except OSError:
            continue
    return None


@contextlib.contextmanager
def _interrupts_raised():
    """SIGTERM, and SIGINT unless it is ignored (a background job), raise KeyboardInterrupt while in here.

    So an interrupted run unwinds: its staging folder is removed, its workers stopped, the old results
    left, and it ends with "interrupted" and exit 130. The previous handlers are put back after.
    """
    import signal
    import threading

    def interrupt(signum, frame):
        raise KeyboardInterrupt

    saved = {}
    if threading.current_thread() is threading.main_thread():
        for kind in (getattr(signal, "SIGINT", None), getattr(signal, "SIGTERM", None)):
            if kind is not None and signal.getsignal(kind) is not signal.SIG_IGN:
                saved[kind] = signal.signal(kind, interrupt)
    try:
        yield
    finally:
        for kind, handler in saved.items():
            signal.signal(kind, handler)


def main(argv: list[str] | None = None) -> int:
    """Entry point of ``rvparc``; returns the exit status (module docstring)."""
    from .mesh.cost import size_policy

    args = _parser().parse_args(argv)
    with _interrupts_raised(), size_policy(getattr(args, "allow_large", False), _progress,
                                           getattr(args, "distances", "geodesic")):
        return _main(args)


def _main(args) -> int:
    commands = {"parcellate": _parcellate_command, "cycle": _cycle_command, "strain": _strain_command,
                "remodel": _remodel_command, "validate": _validate_command, "compare": _compare_command,
                "remesh": _remesh_command,
                "reproducibility": _reproducibility_command, "template": _template_command, "batch": _batch_command,
                "demo": _demo_command}
    try:
        finished = commands[args.command](args)
        text, status = finished if isinstance(finished, tuple) else (finished, 0)
        print(text)
    except RVParcellationError as error:  # the user's input: one line, no traceback
        print(f"rvparc: error: {_one_line(error)}", file=sys.stderr)
        return 2
    except OSError as error:
        print(f"rvparc: error: {_os_error_line(error)}", file=sys.stderr)
        return 2
    except KeyboardInterrupt:
        print("rvparc: interrupted", file=sys.stderr)
        return 130
    except Exception as error:  # anything else is a bug in rv-parcellation  # noqa: BLE001
        if args.debug:
            traceback.print_exc()
            where = "the traceback is above"
        else:
            log = _write_error_log(getattr(args, "out", None))
            where = f"traceback in {log}" if log else "run again with --debug for the traceback"
        kind = "ran out of memory" if isinstance(error, MemoryError) else f"{type(error).__name__}: {_one_line(error)}"
        print(f"rvparc: internal error (a bug in rv-parcellation; please report it): {kind}; {where}", file=sys.stderr)
        return 1
    return status


if __name__ == "__main__":
    sys.exit(main())

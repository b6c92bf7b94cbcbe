"""The ``spectrashade`` command line.

    spectrashade render  SCENE.toml -o OUT.(png|exr) [options]
    spectrashade sweep   SCENE.toml -o DIR [--samples N,N,...] [--placement P,P,...] [options]
    spectrashade compare SCENE.toml -o DIR [--samples N] [--placement P] [options]
    spectrashade info    SCENE.toml
    spectrashade batch   STUDY.toml -o DIR [--scheduler ADDRESS] [--workers N] [--resume] [-q]
    spectrashade lecture -o DIR [--only SLUG,SLUG] [--size PX] [--list] [-q]

Flags override the scene file's ``[render]`` table (docs/design.md, "Command line"). Exit
status: 0 on success, 2 on bad input (one paragraph on stderr, no traceback), 1 on an internal
error (with a traceback to report), 130 on Ctrl-C.
"""

from __future__ import annotations

import argparse
import atexit
import dataclasses
import gc
import os
import sys
import time
import traceback
from pathlib import Path

# one OpenBLAS thread unless the caller chose, before numpy loads it (docs/design.md, "Start-up")
os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")

from spectra import SpectrumError  # noqa: E402
from spectra.display import DISPLAY_MAPPINGS  # noqa: E402
from spectra.sampling import PLACEMENTS  # noqa: E402

from .errors import SceneError  # noqa: E402
from .scene import (EXR_LAYOUTS, GOURAUD_RULES, INTERPOLATIONS, MAX_SAMPLES, MODES,  # noqa: E402
                    SHADING_MODELS, SPECULAR_MODELS)

MAX_ANY_SAMPLES = 471
"""Most samples any range allows (360–830 nm at 1 nm); each range checks its own limit."""


def _positive_int(text: str) -> int:
    try:
        value = int(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected a whole number, got {text!r}") from None
    if value < 1:
        raise argparse.ArgumentTypeError(f"expected a whole number >= 1, got {value}")
    return value


def _samples(text: str) -> int | str:
    return "auto" if text.strip().lower() == "auto" else _positive_int(text)


def _int_list(text: str) -> tuple[int, ...]:
    try:
        values = tuple(int(v) for v in text.split(",") if v.strip())
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected whole numbers separated by commas, got {text!r}") from None
    if not values or any(not 1 <= v <= MAX_ANY_SAMPLES for v in values):
        raise argparse.ArgumentTypeError(f"expected values from 1 to {MAX_SAMPLES} (1 to "
                                         f"{MAX_ANY_SAMPLES} with --wavelengths 360,830), got {text!r}")
    return values


def _placement_list(text: str) -> tuple[str, ...]:
    values = tuple(v.strip() for v in text.split(",") if v.strip())
    unknown = [v for v in values if v not in PLACEMENTS]
    if not values or unknown:
        raise argparse.ArgumentTypeError(f"unknown placement {unknown[0] if unknown else text!r}; "
                                         f"known: {', '.join(PLACEMENTS)}")
    return values


def _number(text: str) -> float:
    try:
        return float(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected a number, got {text!r}") from None


OBSERVER_HELP = ("CIE XYZ observer (colour-science's name, overrides [render] observer): "
                 "'CIE 1931 2 Degree Standard Observer' (default), 'CIE 1964 10 Degree Standard "
                 "Observer', 'CIE 2015 2 Degree Standard Observer', 'CIE 2015 10 Degree Standard "
                 "Observer'")


WAVELENGTHS_HELP = ("the wavelength range START,END in nm integrated over (overrides [render] "
                    "wavelengths): whole numbers with 360 <= START < END <= 830, default 400,700; "
                    "360,830 matches colour-science's sd_to_XYZ")


def _add_wavelengths(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("--wavelengths", metavar="START,END", help=WAVELENGTHS_HELP)


def _add_size(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("--width", type=_positive_int, metavar="W", help="image width in pixels")
    parser.add_argument("--height", type=_positive_int, metavar="H", help="image height in pixels")


def _add_rgb_strategy(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("--rgb-space", metavar="NAME",
                        help="RGB mode: the primaries the channel products are taken in: sRGB "
                             "(default), XYZ or any colour.RGB_COLOURSPACES name (ACEScg, 'ITU-R "
                             "BT.2020', 'Sharp RGB', ...); results go back to XYZ")
    parser.add_argument("--rgb-prefilter", metavar="none|dominant|LIGHT",
                        help="RGB mode: spectral prefiltering (Ward & Eydelberg-Vileshin 2002) by "
                             "the light giving the white diffuser most luminance (dominant) or by "
                             "a named light; none (default) is the naive renderer")


def _check_rgb_strategy(args: argparse.Namespace, scene) -> None:
    """The --rgb-space / --rgb-prefilter values checked before any render, the error naming
    the flag ("--rgb-space (render.rgb_space): unknown RGB colourspace ...")."""
    for key in ("rgb_space", "rgb_prefilter"):
        value = getattr(args, key, None)
        if value is None:
            continue
        try:
            dataclasses.replace(scene.render, **{key: value})
        except SceneError as exc:
            flag = "--" + key.replace("_", "-")
            raise SceneError(str(exc).replace(f"render.{key}:", f"{flag} (render.{key}):", 1)) from None


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(
        prog="spectrashade",
        description="Spectral Phong shading engine: render a TOML scene spectrally or in RGB.")
    sub = parser.add_subparsers(dest="command", required=True, metavar="COMMAND")

    r = sub.add_parser("render", help="render a scene to PNG (display-mapped) or EXR (scene-linear)",
                       description="Render SCENE to OUT; flags override the scene's [render] table.")
    r.add_argument("scene", metavar="SCENE.toml|MESH",
                   help="a scene file, or a mesh file (.obj, .ply, .stl, .glb, .gltf) to render "
                        "directly with a framing camera and the default light rig "
                        "(docs/scene-format.md, 'Rendering a mesh file')")
    r.add_argument("--light", metavar="SPECTRUM",
                   help="with a mesh file: the spectrum of every light (default D65), any "
                        "spectrum name of the scene format (A, FL11, ...)")
    r.add_argument("-o", "--output", required=True, metavar="OUT",
                   help="output file: .png (8-bit, display-mapped) or .exr (scene-linear HDR)")
    r.add_argument("--mode", choices=MODES, help="spectral (N wavelength samples), rgb (3 channels) or exact (the 1 nm integral)")
    r.add_argument("--samples", type=_samples, metavar="N|auto",
                   help="wavelength samples, 1..301 (the size of --wavelengths), or 'auto' to "
                        "choose N and placement for --target-de")
    r.add_argument("--target-de", type=_number, metavar="X",
                   help="ΔE2000 target of --samples auto (default 1.0)")
    r.add_argument("--placement", choices=tuple(PLACEMENTS), help="wavelength placement (default box)")
    _add_size(r)
    r.add_argument("--shading", choices=SHADING_MODELS, help="override every object's shading model")
    r.add_argument("--specular", choices=SPECULAR_MODELS, help="override every material's specular model")
    r.add_argument("--interpolation", choices=INTERPOLATIONS,
                   help="how attributes are interpolated across a triangle: perspective (default, "
                        "perspective-correct) or affine (screen-space linear, as early hardware did)")
    r.add_argument("--gouraud", choices=GOURAUD_RULES,
                   help="how Gouraud faces interpolate vertex colours: barycentric (default, per "
                        "triangle) or scanline (along each polygon's edges, then across the scanline)")
    r.add_argument("--display", choices=DISPLAY_MAPPINGS, help="PNG display mapping (default srgb)")
    r.add_argument("--exposure", type=_number, metavar="X", help="multiply the image by X before output")
    r.add_argument("--gamma", type=_number, metavar="G", help="exponent of --display gamma (default 2.2)")
    r.add_argument("--log-min", type=_number, metavar="I1",
                   help="lowest non-black intensity of --display log (default 0.005)")
    r.add_argument("--exr-layout", choices=EXR_LAYOUTS, help="EXR channels: rgb, xyz or spectral")
    r.add_argument("--half", action="store_true", default=None, help="write half-float EXR channels")
    r.add_argument("--colourspace", metavar="NAME",
                   help="RGB colourspace of the output, any colour.RGB_COLOURSPACES name ('sRGB' "
                        "(default), 'ACEScg', 'ACES2065-1', 'ITU-R BT.2020', 'Display P3', 'ProPhoto "
                        "RGB', ...): the scene's XYZ, relative to D65, through colour-science's "
                        "XYZ_to_RGB; EXRs carry its chromaticities; a PNG needs H.273 primaries "
                        "(sRGB, Display P3, DCI-P3, ITU-R BT.2020) and says them in a cICP chunk")
    r.add_argument("--cat", metavar="NAME",
                   help="chromatic adaptation from D65 to the --colourspace's white when they "
                        "differ (ACES ~D60, ProPhoto D50): colour-science's default CAT02 unless "
                        "another colour.CHROMATIC_ADAPTATION_TRANSFORMS name is given (Bradford, "
                        "CAT16, Von Kries, ...)")
    r.add_argument("--white-balance", metavar="CAT",
                   help="adapt the scene white to the output colourspace's white (D65 for sRGB) "
                        "with a colour-science CAT (CAT02, Bradford, ...)")
    r.add_argument("--achromatic", action="store_true", default=None, help="luminance-only output")
    r.add_argument("--observer", metavar="NAME", help=OBSERVER_HELP)
    _add_wavelengths(r)
    r.add_argument("--sensor", metavar="NAME",
                   help="integrate against a camera's spectral sensitivities instead of the "
                        "observer and write camera RGB (a colour.MSDS_CAMERA_SENSITIVITIES name, "
                        "e.g. 'Nikon 5100 (NPL)'; overrides [render] sensor); spectral or exact mode")
    r.add_argument("--terms", metavar="LIST",
                   help="also write each term of the equation on its own (AOVs): a comma-separated "
                        "list of ambient, diffuse, specular, background, diffuse:NAME, "
                        "specular:NAME, light:NAME (NAME a light's name) or lights (diffuse and "
                        "specular of every light); EXR layers 'diffuse.R', ... (spectral EXRs "
                        "also 'diffuse.S0.555,000000nm', ...) or PNGs "
                        "'OUT.diffuse.png' next to OUT; one extra shading pass each")
    _add_rgb_strategy(r)
    r.add_argument("-q", "--quiet", action="store_true", help="print nothing on success")

    w = sub.add_parser("sweep", help="colour error against run time for several N and placements",
                       description="Render SCENE at each N and placement (and in RGB mode), time it, "
                                   "and measure CIEDE2000 against the exact mode; write sweep.csv, "
                                   "sweep.md and sweep.png into DIR.")
    w.add_argument("scene", metavar="SCENE.toml")
    w.add_argument("-o", "--output", required=True, metavar="DIR", help="output folder (created if missing)")
    w.add_argument("--samples", type=_int_list, default=None, metavar="N,N,...",
                   help="values of N (default 3,4,5,8,10,16,31,61,121)")
    w.add_argument("--placement", type=_placement_list, default=None, metavar="P,P,...",
                   help="placements (default box,midpoint; also prefiltered)")
    w.add_argument("--repeats", type=_positive_int, default=5,
                   help="timed renders per setting (median and quartiles)")
    _add_size(w)
    w.add_argument("--no-rgb", action="store_true", help="leave out the RGB-mode row")
    w.add_argument("--observer", metavar="NAME", help=OBSERVER_HELP)
    _add_wavelengths(w)
    w.add_argument("-q", "--quiet", action="store_true", help="no progress lines")

    c = sub.add_parser("compare", help="spectral vs RGB render of a scene, with CIEDE2000 maps",
                       description="Render SCENE in spectral and in RGB mode (same geometry) and write "
                                   "spectral.png, rgb.png, delta_e.png, side_by_side.png, spectral.exr, "
                                   "rgb.exr and stats.json into DIR. With --strategies: every RGB "
                                   "strategy (naive and prefiltered, in several rendering spaces) "
                                   "against exact spectral, for one or more scenes: "
                                   "strategies.csv, strategies.md and strategies.png.")
    c.add_argument("scene", metavar="SCENE.toml", nargs="+")
    c.add_argument("-o", "--output", required=True, metavar="DIR",
                   help="output folder (created if missing; its parent must exist)")
    c.add_argument("--samples", type=_positive_int, metavar="N",
                   help="wavelength samples, 1..301 (the size of --wavelengths)")
    c.add_argument("--placement", choices=tuple(PLACEMENTS), help="wavelength placement (default box)")
    _add_size(c)
    c.add_argument("--observer", metavar="NAME", help=OBSERVER_HELP)
    _add_wavelengths(c)
    _add_rgb_strategy(c)
    c.add_argument("--strategies", action="store_true",
                   help="compare every RGB strategy with exact spectral rendering (one table and "
                        "one figure for all the scenes given)")
    c.add_argument("-q", "--quiet", action="store_true", help="print nothing on success")

    i = sub.add_parser("info", help="validate a scene and print what it uses and needs")
    i.add_argument("scene", metavar="SCENE.toml|MESH",
                   help="a scene file, or a mesh file: what it holds and the scene a direct "
                        "render of it uses")

    b = sub.add_parser("batch", help="a study of many cases (scenes × lights × materials × settings) on Dask",
                       description="Run every case of STUDY (spectral side against RGB and exact mode) "
                                   "on a Dask cluster; write results.csv (as cases complete), "
                                   "results.parquet, heatmap.png and ranking.csv into DIR.")
    b.add_argument("study", metavar="STUDY.toml")
    b.add_argument("-o", "--output", required=True, metavar="DIR",
                   help="output folder (created if missing; its parent must exist)")
    b.add_argument("--scheduler", metavar="ADDRESS",
                   help="an existing Dask scheduler, e.g. tcp://host:8786 (default: a local cluster)")
    b.add_argument("--workers", type=_positive_int, metavar="N",
                   help="worker processes of the local cluster (default: the cores); with "
                        "--scheduler, the workers to wait for (default 1)")
    b.add_argument("--resume", action="store_true",
                   help="run only the cases not yet complete in DIR")
    b.add_argument("-q", "--quiet", action="store_true", help="no progress line, no summary")

    g = sub.add_parser("lecture", help="the shading lecture as a gallery of figures (PNGs and index.html)",
                       description="Render one figure per idea of the shading lecture, each with a "
                                   "caption stating its claim and the numbers measured on it, into "
                                   "DIR: one PNG per figure, index.html (plain HTML) and "
                                   "contact_sheet.png.")
    g.add_argument("-o", "--output", metavar="DIR",
                   help="output folder (created if missing; its parent must exist)")
    g.add_argument("--only", metavar="SLUG,SLUG",
                   help="render only these figures (their slugs: see --list)")
    g.add_argument("--size", type=_positive_int, default=192, metavar="PX",
                   help="panel size in pixels (default 192; made odd)")
    g.add_argument("--list", action="store_true", help="list the figures (slug and title) and exit")
    g.add_argument("-q", "--quiet", action="store_true", help="no progress lines")
    return parser


def _load(args: argparse.Namespace):
    """The scene of ``args.scene`` with ``--observer`` and ``--wavelengths`` (if given) as its
    ``[render] observer`` and ``wavelengths``, so that everything reading the scene's
    settings (tables, the white, --samples auto) uses them. Raises SceneError naming the flag
    for a name that is not a CIE XYZ observer or a range that is not one."""
    import dataclasses

    from spectra import wavelength_range
    from spectra.cmfs import xyz_observer


    changes = {}
    if args.observer is not None:  # checked before the scene is read: a typo fails at once
        try:
            changes["observer"] = xyz_observer(args.observer)
        except SpectrumError as exc:
            raise SceneError(f"--observer: {exc}") from None
    if getattr(args, "wavelengths", None) is not None:
        try:
            changes["wavelengths"] = wavelength_range(args.wavelengths,
                                                      "--wavelengths (render.wavelengths)")
        except SpectrumError as exc:
            raise SceneError(str(exc)) from None
    scene = _load_scene(args.scene, getattr(args, "light", None))
    if not changes:
        return scene
    return dataclasses.replace(scene, render=dataclasses.replace(scene.render, **changes))


def _load_scene(path: str, light: str | None = None):
    """The scene file ``path``, or the scene around a mesh file (:mod:`engine.file_scene`)
    with ``--light``'s spectrum; SceneError for --light with a scene file."""
    from .file_scene import is_mesh_file, mesh_file_scene
    from .scene import load_scene

    if is_mesh_file(path):
        return mesh_file_scene(path, light)
    if light is not None:
        raise SceneError(f"--light {light!r}: applies to rendering a mesh file directly; "
                         f"{path} is a scene file, whose [[light]] tables name their spectra")
    return load_scene(path)


def _render(args: argparse.Namespace) -> int:
    from .output import check_output, save_result
    from .compile_ahead import cold_compile_estimate, shading_cached
    from .kernels import kernels_cached
    from .numba_setup import set_up_numba
    from .rendering import render

    t0 = time.perf_counter()
    scene = _load(args)
    output = {k: getattr(args, k) for k in ("display", "exposure", "gamma", "log_min", "exr_layout",
                                            "half", "colourspace", "cat")
              if getattr(args, k) is not None}
    # checked now, not after a long render; the result then carries them to save_result
    try:
        scene = dataclasses.replace(scene, output=dataclasses.replace(scene.output, **output))
    except SceneError as exc:  # name the flag: "output.cat: ..." → "--cat: ..."
        message = str(exc)
        for key in output:
            message = message.replace(f"output.{key}:", f"--{key.replace('_', '-')} (output.{key}):")
        raise SceneError(message) from None
    _check_rgb_strategy(args, scene)
    layout = scene.output.exr_layout
    mode = args.mode or scene.render.mode
    sensor = scene.render.sensor
    if args.sensor is not None:
        from spectra.sensors import resolve_sensor

        try:
            sensor = resolve_sensor(args.sensor, where="--sensor")
        except SpectrumError as exc:
            raise SceneError(str(exc)) from None
    check_output(args.output, layout=layout, mode=mode, colourspace=scene.output.colourspace,
                 display=scene.output.display, sensor=sensor)
    suffix = Path(args.output).suffix.lower()
    terms = None
    if args.terms is not None:  # checked now, with the term PNGs' destinations
        from .output import term_path
        from .terms import parse_terms

        terms = parse_terms(args.terms, scene, where="--terms")
        if suffix == ".png":
            for term in terms:
                check_output(term_path(args.output, term.name), colourspace=scene.output.colourspace,
                             display=scene.output.display, sensor=sensor)
    if not args.quiet and not (kernels_cached() and shading_cached(scene)):
        print(f"compiling the numba kernels (first run only; {cold_compile_estimate(scene)} on 2 "
              "cores) ...",
              file=sys.stderr, flush=True)
    set_up_numba()  # still in the start-up the collector is held off for
    _resume_collection()
    result = render(scene, spectrum=(suffix == ".exr" and layout == "spectral"),
                    mode=args.mode, samples=args.samples, target_de=args.target_de,
                    placement=args.placement,
                    width=args.width, height=args.height, shading=args.shading,
                    specular=args.specular, white_balance=args.white_balance,
                    achromatic=args.achromatic, sensor=sensor if args.sensor is not None else None,
                    terms=[t.name if t.light is None else f"{t.kind}:{scene.lights[t.light].name}"
                           for t in terms] if terms else None,
                    rgb_space=args.rgb_space, rgb_prefilter=args.rgb_prefilter,
                    interpolation=args.interpolation, gouraud=args.gouraud)
    t1 = time.perf_counter()
    counts = save_result(result, args.output)
    t2 = time.perf_counter()
    if not args.quiet:
        s = result.settings
        what = {"rgb": "rgb mode", "exact": f"exact (1 nm grid, N={result.sampling.n})"}.get(
            s.mode, f"spectral, N={result.sampling.n} {result.sampling.placement}")
        if not s.wavelengths.is_default:
            what += f", {s.wavelengths}"
        if s.mode == "rgb" and (s.rgb_space != "sRGB" or s.rgb_prefilter != "none"):
            what += f" ({s.rgb_space}, prefilter {s.rgb_prefilter})"
        stages = ", ".join(f"{k} {v * 1000:.0f} ms" for k, v in result.timings.items() if k != "total")
        print(f"{args.output}: {s.width}×{s.height}, {what}; render {t1 - t0:.2f} s ({stages}), "
              f"write {t2 - t1:.2f} s")
        if counts.get("negative") or counts.get("over"):
            print(f"  display clipping: {counts['negative']} pixels out of gamut (negative "
                  f"channel set to 0), {counts['over']} pixels above 1 (clipped per channel)")
        if result.terms:
            where = (", ".join(counts["terms"].values()) if "terms" in counts
                     else f"layers of {args.output}")
            print(f"  terms: {', '.join(result.terms)} ({where}; terms "
                  f"{result.timings.get('terms', 0.0) * 1000:.0f} ms)")
        for note in counts.get("notes", ()):  # EXR values clamped, lost to 0, subnormal, scaled
            print(f"  {note}")
        for note in result.notes:
            print(f"  note: {note}")
    elif counts.get("clamped") or counts.get("underflow") or counts.get("subnormal"):
        # -q silences success, not a file that lost values: say so on stderr
        for note in counts["notes"]:
            print(f"spectrashade: warning: {args.output}: {note}", file=sys.stderr)
    return 0


def _sweep(args: argparse.Namespace) -> int:
    from .output.atomic import check_output_folder
    from .tools.sweep import DEFAULT_PLACEMENTS, DEFAULT_SAMPLES, markdown_table, recommendation_lines, sweep

    scene = _load(args)
    out = check_output_folder(args.output, where="-o")  # before the renders
    result = sweep(scene, out, samples=args.samples or DEFAULT_SAMPLES,
                   placements=args.placement or DEFAULT_PLACEMENTS, repeats=args.repeats,
                   include_rgb=not args.no_rgb, progress=None if args.quiet else print,
                   width=args.width, height=args.height)
    if not args.quiet:
        print()
        print(markdown_table(result))
        print("\n".join(recommendation_lines(result)))
        print(f"wrote {', '.join(str(p) for p in result.files.values())}")
    return 0


def _compare(args: argparse.Namespace) -> int:
    from .tools.compare import compare

    if args.strategies:
        from .tools.strategies import compare_strategies

        for flag in ("samples", "placement", "rgb_space", "rgb_prefilter"):
            if getattr(args, flag) is not None:
                raise SceneError(f"--{flag.replace('_', '-')}: not used by compare --strategies "
                                 "(it renders exact mode and every strategy)")
        scenes = [_load(argparse.Namespace(scene=path, observer=args.observer,
                                           wavelengths=args.wavelengths)) for path in args.scene]
        compare_strategies(scenes, args.output, width=args.width, height=args.height,
                           progress=None if args.quiet else print)
        return 0
    if len(args.scene) > 1:
        raise SceneError(f"compare takes one scene ({len(args.scene)} given); several scenes "
                         "go with --strategies")
    args.scene = args.scene[0]
    scene = _load(args)
    _check_rgb_strategy(args, scene)
    compare(scene, args.output, samples=args.samples, placement=args.placement,
            width=args.width, height=args.height, rgb_space=args.rgb_space,
            rgb_prefilter=args.rgb_prefilter, progress=None if args.quiet else print)
    return 0


def _batch(args: argparse.Namespace) -> int:
    from .tools.study import load_study

    study = load_study(args.study)  # every check before anything starts
    from .tools.batch import BatchInterrupted, run_batch, summary

    try:
        result = run_batch(study, args.output, scheduler=args.scheduler, workers=args.workers,
                           resume=args.resume, stream=None if args.quiet else sys.stderr)
    except BatchInterrupted as exc:
        r = exc.result
        print(f"spectrashade: interrupted: {len(r.table.rows)} of {len(study.cases)} cases are "
              f"complete in {r.table.path}; run the same command with --resume for the rest",
              file=sys.stderr)
        return 130
    if not args.quiet:
        print(summary(result))
    if result.failed:
        print(f"spectrashade: {result.failed} case(s) failed; see {result.out_dir / 'failures.csv'} "
              "(--resume runs them again)", file=sys.stderr)
        return 1
    return 0


def _lecture(args: argparse.Namespace) -> int:
    from .tools.lecture import FIGURES, run_lecture

    if args.list:
        for spec in FIGURES:
            print(f"{spec.slug:<18} {spec.title}")
        return 0
    if args.output is None:
        raise SceneError("lecture: -o DIR is required (the folder to write the gallery into)")
    if args.size < 16:
        raise SceneError(f"--size: expected at least 16 pixels a panel, got {args.size}")
    run_lecture(args.output, size=args.size, only=args.only, progress=None if args.quiet else print)
    return 0


def main(argv: list[str] | None = None) -> int:
    """Run one command: ``argv`` (default: ``sys.argv[1:]``); returns the exit status.

    Without ``argv`` this process is the program (``spectrashade``, ``python -m engine.cli``),
    which exits after the command: its start-up runs with the garbage collector held off
    (:func:`_hold_collection`), and what is left at the end is frozen (:func:`_freeze_at_exit`).
    An in-process call with a list leaves the collector alone."""
    if argv is None:
        _hold_collection()
        atexit.register(_freeze_at_exit)
    try:
        parser = build_parser()
        args = parser.parse_args(argv)
        if args.command == "render":
            return _render(args)  # resumes collecting once numba is set up
        _resume_collection()  # the other commands may run many renders: collect as usual
        if args.command == "sweep":
            return _sweep(args)
        if args.command == "compare":
            return _compare(args)
        if args.command == "batch":
            return _batch(args)
        if args.command == "lecture":
            return _lecture(args)
        from .file_scene import is_mesh_file
        from .tools.info import asset_info, scene_info

        if is_mesh_file(args.scene):  # what the file holds, even if a render of it cannot run
            print(asset_info(args.scene), flush=True)
        print(scene_info(_load_scene(args.scene)))
        return 0
    except (SceneError, SpectrumError) as exc:
        print(f"spectrashade: error: {exc}", file=sys.stderr)
        return 2
    except OSError as exc:  # e.g. the disk filled up while writing
        print(f"spectrashade: error: {exc.filename or ''}: {exc.strerror or exc}", file=sys.stderr)
        return 2
    except KeyboardInterrupt:
        print("spectrashade: interrupted", file=sys.stderr)
        return 130
    except Exception:  # an engine bug, not bad input: keep the traceback for the report
        traceback.print_exc()
        print("spectrashade: internal error (a bug: please report it with the traceback above)",
              file=sys.stderr)
        return 1
    finally:
        _resume_collection()


_collection_held = False
"""Whether :func:`_hold_collection` disabled the collector and :func:`_resume_collection` has
not yet enabled it again."""


def _hold_collection() -> None:
    """Hold off the cyclic garbage collector for the program's start-up (:func:`main` without
    ``argv``): the imports and numba's set-up allocate about a million objects and free
    almost none, and collecting them (twice in full, then once more at exit) cost 0.2–0.3 s
    of CPU in a warm demo render. :func:`_resume_collection` ends it."""
    global _collection_held
    if gc.isenabled():
        gc.disable()
        _collection_held = True


def _freeze_at_exit() -> None:
    """At the program's exit (an ``atexit`` handler of :func:`main` without ``argv``; the
    interpreter collects after every handler has run): ``gc.freeze()``, so that its final
    collection does not scan what the process holds. After a cold render that is numba's
    compile results, and the scan took 0.6 s of the 0.75 s the demo's exit took (0.11 s
    frozen); objects are still freed, and every other exit handler runs."""
    gc.freeze()


def _resume_collection() -> None:
    """End of start-up: freeze what it allocated (``gc.freeze``: the collector never scans
    those objects again, not even at exit) and collect as usual from here; a no-op unless
    :func:`_hold_collection` held the collector."""
    global _collection_held
    if _collection_held:
        _collection_held = False
        gc.freeze()
        gc.enable()


if __name__ == "__main__":
    sys.exit(main())

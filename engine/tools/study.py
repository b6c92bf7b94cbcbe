"""Study files (TOML) for ``spectrashade batch``: base scenes and the axes to vary → cases.

A study names one or more base scenes and the axes to vary; its cases are every combination
of the axes' values (scenes × lights × materials × spectral settings × image sizes). Each
case is rendered on its spectral side (``spectral`` mode with N and a placement, or
``exact``), in RGB mode and in exact mode, and compared (:mod:`engine.tools.batch`).

The file format (every key optional unless marked; the reference is docs/batch.md)::

    [study]
    name = "lights"                       # default: the file's stem
    scenes = ["../scenes/colorchecker.toml"]   # required: base scenes, relative to this file
    keep = ["images", "exr"]              # per-case outputs besides the statistics
    numba_threads = 1                     # numba threads per case (parallelism is across cases)

    [axes]
    mode = ["exact", "spectral"]          # the spectral side (default ["spectral"])
    samples = [8, 31]                     # N of spectral mode (default: each scene's)
    placement = ["box", "midpoint"]       # (default: each scene's)
    size = [[8, 6], 0.25]                 # [width, height], or a fraction of each scene's size

    [axes.light]                          # every targeted [[light]] gets each spectrum in turn
    spectra = ["D65", "Philips TL-84", { csv = "lamp.csv" }]
    sets = ["illuminants", "light sources"]   # all of colour-science's that cover 400–700 nm
    lights = [0]                          # which lights (indices or names; default: all)

    [axes.material]                       # the targeted materials' terms get each spectrum
    spectra = ["colorchecker:red", { csv = "../spectra/metamer_1.csv" }]
    charts = ["colorchecker"]             # the 24 patches of "ColorChecker N Ohta"
    materials = ["patch"]                 # which materials (default: all)
    terms = ["kd"]                        # which coefficients: kd, ks, ka (default kd)

    [plot]
    rows = "light"                        # heatmap rows: an axis name
    columns = "object"                    # heatmap columns: an axis name or "object"

Every error is a :class:`~engine.errors.SceneError` naming the study file, the key and what
was expected (unknown keys with the closest known key), raised before anything is rendered;
the base scenes are loaded and validated here too. Members of a light *set* whose data do not
cover 400–700 nm are skipped and listed in :attr:`Study.skipped`; a spectrum named explicitly
must cover it (as in a scene file).
"""

from __future__ import annotations

import dataclasses
import hashlib
import json
import os
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from spectra import (PLACEMENTS, Spectrum, SpectrumError, colorchecker_patch_names,
                     illuminant_names, light_source_names, resolve_spectrum)
from spectra.grid import DEFAULT_RANGE, WAVELENGTH_MAX, WAVELENGTH_MIN
from spectra.sources import named_light

from ..errors import SceneError
from ..scene import Scene, _Reader, load_scene, read_toml
from ..values import describe as _describe
from ..values import suggest as _suggest

SPECTRAL_MODES = ("spectral", "exact")
"""Modes of a case's spectral side; every case is also rendered in RGB mode and exact mode."""

LIGHT_SETS = {"illuminants": illuminant_names, "light sources": light_source_names}
"""Whole sets of light spectra an ``[axes.light]`` may name: colour-science's."""

CHARTS = {"colorchecker": lambda: [f"colorchecker:{n}" for n in colorchecker_patch_names()]}
"""Charts an ``[axes.material]`` may name: spectrum references of their patches."""

KEEP = ("images", "exr")
"""Per-case outputs a study may keep besides its statistics."""

TERMS = ("kd", "ks", "ka")
AXES = ("scene", "light", "material", "mode", "samples", "placement", "size")
"""The axes, in the order cases are enumerated (the last varies fastest)."""
PLOT_AXES = AXES + ("object",)

_TOP = ("study", "axes", "plot")
_STUDY = ("name", "scenes", "keep", "numba_threads")
_AXES = ("mode", "samples", "placement", "size", "light", "material")
_LIGHT = ("spectra", "sets", "lights")
_MATERIAL = ("spectra", "charts", "materials", "terms")
_PLOT = ("rows", "columns")


@dataclass(frozen=True)
class AxisValue:
    """One value of the light or material axis: its label (unique within the axis) and its
    spectrum on the 1 nm grid."""

    label: str
    spectrum: Spectrum


@dataclass(frozen=True)
class Setting:
    """The spectral side of a case: ``mode`` and, in spectral mode, N and the placement (None:
    the scene's own)."""

    mode: str
    samples: int | str | None = None
    placement: str | None = None


@dataclass(frozen=True)
class CaseTask:
    """What one task needs besides its base scene: small, picklable, self-contained (the
    spectra travel as values, so workers need no data files)."""

    case_id: str
    mode: str
    samples: int | str | None
    placement: str | None
    width: int
    height: int
    light: np.ndarray | None = None
    light_label: str = ""
    light_targets: tuple[int, ...] = ()
    material: np.ndarray | None = None
    material_label: str = ""
    material_targets: tuple[str, ...] = ()
    material_terms: tuple[str, ...] = ("kd",)
    numba_threads: int = 1
    images: bool = False


@dataclass(frozen=True)
class Case:
    """One case of a study: indices into the study's axes and its size in pixels."""

    index: int
    case_id: str
    scene: int
    light: int | None
    material: int | None
    setting: Setting
    width: int
    height: int


@dataclass
class Study:
    """A validated study file with its base scenes loaded and its cases enumerated."""

    path: Path
    name: str
    scene_refs: list[str]
    scenes: list[Scene]
    lights: list[AxisValue]
    light_targets: list[tuple[int, ...]]      # per scene: indices of its lights
    materials: list[AxisValue]
    material_targets: list[tuple[str, ...]]   # per scene: names of its materials
    material_terms: tuple[str, ...]
    settings: list[Setting]
    sizes: list[tuple[int, int] | float | None]
    keep: frozenset[str]
    numba_threads: int
    plot_rows: str | None
    plot_columns: str | None
    skipped: list[str] = field(default_factory=list)
    cases: list[Case] = field(default_factory=list)

    @property
    def max_objects(self) -> int:
        return max((len(s.objects) for s in self.scenes), default=0)

    def varied(self) -> list[str]:
        """The axes with more than one value among the cases."""
        out = []
        for axis in AXES:
            if len({axis_value(self, c, axis) for c in self.cases}) > 1:
                out.append(axis)
        return out

    def fingerprint(self) -> str:
        """A hash of every case id: equal for the same cases of the same scenes."""
        return hashlib.sha256("\n".join(c.case_id for c in self.cases).encode()).hexdigest()[:16]

    def task(self, case: Case) -> CaseTask:
        """The picklable task description of ``case`` (its base scene travels separately)."""
        light = self.lights[case.light] if case.light is not None else None
        material = self.materials[case.material] if case.material is not None else None
        s = case.setting
        return CaseTask(
            case_id=case.case_id, mode=s.mode, samples=s.samples, placement=s.placement,
            width=case.width, height=case.height,
            light=None if light is None else np.array(light.spectrum.full),
            light_label=light.label if light else "",
            light_targets=self.light_targets[case.scene] if light else (),
            material=None if material is None else np.array(material.spectrum.full),
            material_label=material.label if material else "",
            material_targets=self.material_targets[case.scene] if material else (),
            material_terms=self.material_terms, numba_threads=self.numba_threads,
            images=bool(self.keep))


def axis_value(study: Study, case: Case, axis: str) -> Any:
    """The value of ``axis`` for ``case`` as the results table shows it."""
    if axis == "scene":
        return study.scene_refs[case.scene]
    if axis == "light":
        if case.light is None:
            return " + ".join(l.spectrum.label for l in study.scenes[case.scene].lights)
        return study.lights[case.light].label
    if axis == "material":
        return "" if case.material is None else study.materials[case.material].label
    if axis == "mode":
        return case.setting.mode
    if axis == "samples":
        return case.setting.samples
    if axis == "placement":
        return case.setting.placement
    if axis == "size":
        return f"{case.width}x{case.height}"
    raise KeyError(axis)


def _full_spectrum(full: np.ndarray, label: str) -> Spectrum:
    """A Spectrum from its values on 360–830 nm (a task carries those, for any range)."""
    full = np.array(full, dtype=np.float64)
    return Spectrum(np.ascontiguousarray(full[DEFAULT_RANGE.full_slice]), label, full=full)


def case_scene(scene: Scene, task: CaseTask) -> Scene:
    """The base ``scene`` with the case's light and material spectra put in (pure: the base
    scene is not changed)."""
    if task.light is not None:
        light = _full_spectrum(task.light, task.light_label)
        lights = [dataclasses.replace(l, spectrum=light) if i in task.light_targets else l
                  for i, l in enumerate(scene.lights)]
        scene = dataclasses.replace(scene, lights=lights)
    if task.material is not None:
        spec = _full_spectrum(task.material, task.material_label)
        terms = {t: spec for t in task.material_terms}
        materials = {k: dataclasses.replace(m, **terms) if k in task.material_targets else m
                     for k, m in scene.materials.items()}
        scene = dataclasses.replace(scene, materials=materials)
    return scene


# ----------------------------------------------------------------------------- reading

def load_study(path: str | os.PathLike) -> Study:
    """Read and validate a study file, load its base scenes and enumerate its cases.

    Raises :class:`SceneError` naming the file, the key and what was expected.
    """
    path = Path(path)
    data = read_toml(path, "study")
    return study_from_dict(data, base_dir=path.parent, source=str(path), path=path)


def study_from_dict(data: dict, *, base_dir: str | os.PathLike = ".", source: str = "<study>",
                    path: Path | None = None) -> Study:
    """Build a :class:`Study` from the parsed TOML structure (Python callers may use this)."""
    base = Path(base_dir)
    top = _Reader(data, "", _TOP, source)
    st = _Reader(top.raw("study", {}), "study", _STUDY, source)
    ax = _Reader(top.raw("axes", {}), "axes", _AXES, source)
    pl = _Reader(top.raw("plot", {}), "plot", _PLOT, source)
    if not st.has("scenes"):
        raise st.error("missing; expected a list of base scene files, e.g. "
                       "scenes = [\"../scenes/colorchecker.toml\"]", "scenes")
    scene_refs = _list(st, "scenes", None, _is_str, "scene file paths (strings)")
    scenes = [load_scene(_relative(base, ref)) for ref in scene_refs]
    keep = _list(st, "keep", [], lambda v: isinstance(v, str) and v in KEEP,
                 f"names from {', '.join(map(repr, KEEP))}")
    numba_threads = st.integer("numba_threads", 1)
    name = st.string("name", None) or (path.stem if path else "study")

    modes = _list(ax, "mode", ["spectral"], lambda v: isinstance(v, str) and v in SPECTRAL_MODES,
                  "modes of the spectral side, 'spectral' or 'exact' (every case is also "
                  "rendered in RGB mode, which it is compared with)")
    samples = _list(ax, "samples", None,
                    lambda v: v == "auto" or (_is_int(v) and 1 <= v <= 301),
                    "whole numbers from 1 to 301, or \"auto\"")
    placements = _list(ax, "placement", None, lambda v: isinstance(v, str) and v in PLACEMENTS,
                       f"placements ({', '.join(PLACEMENTS)})")
    if "spectral" not in modes:
        for key, value in (("samples", samples), ("placement", placements)):
            if value is not None:
                raise ax.error("given, but no mode of axes.mode is 'spectral' (exact mode is "
                               "the 1 nm grid: N = 301, box)", key)
    sizes = _list(ax, "size", [None], _is_size,
                  "[width, height] in pixels (whole numbers >= 1) or a fraction > 0 of each "
                  "scene's [render] size")
    settings = _settings(modes, samples, placements)

    lights, light_targets, skipped = _light_axis(ax, scenes, scene_refs, base, source)
    materials, material_targets, terms = _material_axis(ax, scenes, scene_refs, base, source)

    rows, columns = (pl.choice(k, None, PLOT_AXES) for k in ("rows", "columns"))
    if rows is not None and rows == columns:
        raise pl.error(f"rows and columns are both {rows!r}; choose two different axes", "columns")
    if rows == "object":
        raise pl.error("'object' may only be the columns", "rows")

    study = Study(path=path or Path(source), name=name, scene_refs=scene_refs, scenes=scenes,
                  lights=lights, light_targets=light_targets, materials=materials,
                  material_targets=material_targets, material_terms=terms, settings=settings,
                  sizes=sizes, keep=frozenset(keep), numba_threads=numba_threads,
                  plot_rows=rows, plot_columns=columns, skipped=skipped)
    study.cases = _enumerate(study, [_scene_digest(s) for s in study.scenes], source)
    return study


# ----------------------------------------------------------------------------- helpers

def _is_str(v: Any) -> bool:
    return isinstance(v, str) and bool(v)


def _is_int(v: Any) -> bool:
    return isinstance(v, int) and not isinstance(v, bool)


def _is_size(v: Any) -> bool:
    if isinstance(v, list):
        return len(v) == 2 and all(_is_int(x) and x >= 1 for x in v)
    return isinstance(v, int | float) and not isinstance(v, bool) and np.isfinite(v) and v > 0


def _list(r: _Reader, key: str, default: Any, ok, expected: str) -> Any:
    """A non-empty list whose items pass ``ok``, without repeats; ``default`` when absent."""
    if not r.has(key):
        return default
    value = r.raw(key)
    if not isinstance(value, list) or not value:
        raise r.error(f"expected a non-empty list of {expected}, got {_describe(value)}", key)
    for i, item in enumerate(value):
        if not ok(item):
            hint = ""
            if isinstance(item, str):
                choices = {"mode": SPECTRAL_MODES, "placement": tuple(PLACEMENTS), "keep": KEEP}.get(key)
                hint = _suggest(item, choices) if choices else ""
            raise r.error(f"item {i + 1}: expected {expected}, got {_describe(item)}{hint}", key)
    seen = []
    for item in value:
        if item in seen:
            raise r.error(f"{item!r} is listed twice", key)
        seen.append(item)
    return value


def _relative(base: Path, ref: str) -> Path:
    p = Path(ref)
    return p if p.is_absolute() else base / p


def _scene_digest(scene: Scene) -> str:
    """A hash of the base scene's file (its bytes), so that an edited scene is another case."""
    if scene.path is None:
        return ""
    try:
        return hashlib.sha256(Path(scene.path).read_bytes()).hexdigest()[:16]
    except OSError:
        return ""


def _settings(modes: list[str], samples: list | None, placements: list | None) -> list[Setting]:
    out = []
    for mode in modes:
        if mode == "exact":
            out.append(Setting("exact", 301, "box"))
            continue
        for n in samples or [None]:
            for p in placements or [None]:
                out.append(Setting("spectral", n, p))
    return out


def _resolve(r: _Reader, key: str, i: int, ref: Any, base: Path) -> Spectrum:
    try:
        return resolve_spectrum(ref, base_dir=base, where=f"{r.loc(key)}[{i}]")
    except SpectrumError as exc:
        raise SceneError(str(exc)) from None


def _unique_labels(values: list[AxisValue]) -> list[AxisValue]:
    """Make labels unique within an axis (two inline tables are both 'table'): '#2', '#3'."""
    count: dict[str, int] = {}
    out = []
    for v in values:
        n = count.get(v.label, 0) + 1
        count[v.label] = n
        out.append(v if n == 1 else AxisValue(f"{v.label} #{n}", v.spectrum))
    return out


def _set_members(name: str) -> tuple[list[AxisValue], list[str]]:
    """The members of a light set that cover 400–700 nm, and those skipped (with why)."""
    members, skipped = [], []
    for member in LIGHT_SETS[name]():
        sd = named_light(member)
        lo, hi = float(sd.wavelengths[0]), float(sd.wavelengths[-1])
        if lo > WAVELENGTH_MIN or hi < WAVELENGTH_MAX:
            skipped.append(f"{member} ({name}: {lo:g}–{hi:g} nm)")
            continue
        members.append(AxisValue(member, resolve_spectrum(member)))
    return members, skipped


def _light_axis(ax: _Reader, scenes: list[Scene], refs: list[str], base: Path,
                source: str) -> tuple[list[AxisValue], list[tuple[int, ...]], list[str]]:
    if not ax.has("light"):
        return [], [() for _ in scenes], []
    r = _Reader(ax.raw("light"), "axes.light", _LIGHT, source)
    if not (r.has("spectra") or r.has("sets")):
        raise r.error("needs 'spectra' (a list of spectrum references) or 'sets' "
                      f"({', '.join(map(repr, LIGHT_SETS))})")
    refs_ = _list(r, "spectra", [], lambda v: not isinstance(v, bool), "spectrum references")
    values = [AxisValue(s.label, s) for s in (_resolve(r, "spectra", i, ref, base)
                                              for i, ref in enumerate(refs_))]
    sets = _list(r, "sets", [], lambda v: isinstance(v, str) and v in LIGHT_SETS,
                 f"set names ({', '.join(map(repr, LIGHT_SETS))})")
    skipped: list[str] = []
    for name in sets:
        members, skip = _set_members(name)
        values += members
        skipped += skip
    targets_raw = _list(r, "lights", None, lambda v: _is_int(v) or _is_str(v),
                        "light indices (0 = the first [[light]]) or light names")
    targets = []
    for scene, ref in zip(scenes, refs):
        if not scene.lights:
            raise r.error(f"scene {ref!r} has no [[light]] to give the light axis's spectra to")
        if targets_raw is None:
            targets.append(tuple(range(len(scene.lights))))
            continue
        names = [l.name for l in scene.lights]
        idx = []
        for t in targets_raw:
            if _is_int(t):
                if not 0 <= t < len(scene.lights):
                    raise r.error(f"scene {ref!r} has {len(scene.lights)} lights; index {t} is "
                                  f"not one of 0–{len(scene.lights) - 1}", "lights")
                idx.append(t)
            elif t in names:
                idx.append(names.index(t))
            else:
                raise r.error(f"scene {ref!r} has no light named {t!r}" + _suggest(t, names)
                              + f"; its lights: {', '.join(names)}", "lights")
        targets.append(tuple(sorted(set(idx))))
    return _unique_labels(values), targets, skipped


def _material_axis(ax: _Reader, scenes: list[Scene], refs: list[str], base: Path,
                   source: str) -> tuple[list[AxisValue], list[tuple[str, ...]], tuple[str, ...]]:
    if not ax.has("material"):
        return [], [() for _ in scenes], ("kd",)
    r = _Reader(ax.raw("material"), "axes.material", _MATERIAL, source)
    if not (r.has("spectra") or r.has("charts")):
        raise r.error("needs 'spectra' (a list of spectrum references) or 'charts' "
                      f"({', '.join(map(repr, CHARTS))})")
    refs_ = _list(r, "spectra", [], lambda v: not isinstance(v, bool), "spectrum references")
    values = [AxisValue(s.label, s) for s in (_resolve(r, "spectra", i, ref, base)
                                              for i, ref in enumerate(refs_))]
    for chart in _list(r, "charts", [], lambda v: isinstance(v, str) and v in CHARTS,
                       f"chart names ({', '.join(map(repr, CHARTS))})"):
        values += [AxisValue(ref.partition(":")[2], resolve_spectrum(ref)) for ref in CHARTS[chart]()]
    terms = tuple(_list(r, "terms", ["kd"], lambda v: isinstance(v, str) and v in TERMS,
                        f"material coefficients ({', '.join(TERMS)})"))
    targets_raw = _list(r, "materials", None, _is_str, "material names")
    targets = []
    for scene, ref in zip(scenes, refs):
        if targets_raw is None:
            targets.append(tuple(scene.materials))
            continue
        for t in targets_raw:
            if t not in scene.materials:
                raise r.error(f"scene {ref!r} has no material named {t!r}"
                              + _suggest(t, scene.materials)
                              + f"; its materials: {', '.join(scene.materials)}", "materials")
        targets.append(tuple(targets_raw))
    return _unique_labels(values), targets, terms


def _pixels(scene: Scene, size: Any) -> tuple[int, int]:
    if size is None:
        return int(scene.render.width), int(scene.render.height)
    if isinstance(size, list):
        return int(size[0]), int(size[1])
    return (max(1, int(round(scene.render.width * size))),
            max(1, int(round(scene.render.height * size))))


def _value_digest(spectrum: Spectrum) -> str:
    return hashlib.sha256(np.ascontiguousarray(spectrum.values).tobytes()).hexdigest()[:16]


def _enumerate(study: Study, digests: list[str], source: str) -> list[Case]:
    cases: list[Case] = []
    seen: dict[str, int] = {}
    lights = range(len(study.lights)) if study.lights else [None]
    materials = range(len(study.materials)) if study.materials else [None]
    for si, scene in enumerate(study.scenes):
        for li in lights:
            for mi in materials:
                for setting in study.settings:
                    for size in study.sizes:
                        w, h = _pixels(scene, size)
                        key = {
                            "scene": [study.scene_refs[si], digests[si]],
                            "light": None if li is None else [study.lights[li].label,
                                                              _value_digest(study.lights[li].spectrum),
                                                              list(study.light_targets[si])],
                            "material": None if mi is None else [
                                study.materials[mi].label, _value_digest(study.materials[mi].spectrum),
                                list(study.material_targets[si]), list(study.material_terms)],
                            "setting": [setting.mode, setting.samples, setting.placement],
                            "size": [w, h],
                        }
                        case_id = hashlib.sha256(json.dumps(key, sort_keys=True).encode()).hexdigest()[:12]
                        case = Case(len(cases), case_id, si, li, mi, setting, w, h)
                        if case_id in seen:
                            other = cases[seen[case_id]]
                            raise SceneError(
                                f"{source}: axes: cases {other.index + 1} and {case.index + 1} are the "
                                f"same ({', '.join(f'{a} = {axis_value(study, case, a)!r}' for a in AXES)}); "
                                "a value is listed twice (a scene, or sizes that give the same pixels)")
                        seen[case_id] = case.index
                        cases.append(case)
    return cases

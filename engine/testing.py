"""Validating colour transforms in tests: spectral references, ΔE2000 assertions, a pytest plugin.

A colour pipeline's authors check their code (an XYZ → RGB matrix, a chromatic adaptation, an
encoding, a display mapping, a whole render path) against spectral ground truth, in their own
pytest suites. Everything here is a plain function; the pytest plugin (registered through the
``pytest11`` entry point ``spectrashade``, so installed with the distribution) only exposes them
as fixtures:

====================================  ==========================================================
fixture                               what it gives
====================================  ==========================================================
``colorchecker_references``           :func:`colorchecker_references` (a factory: call it)
``chart_references``                  :func:`chart_references` (any chart of :data:`CHARTS`)
``spectral_references``               :func:`spectral_references`
``render_reference``                  :func:`render_reference`
``check_transform``                   :func:`check_transform` with ``heatmap_dir`` bound to the
                                      test's ``tmp_path`` (for its ``mean=``/``p95=``/``max=``)
``delta_e``                           :func:`assert_delta_e` with ``heatmap_dir`` bound to the
                                      test's ``tmp_path`` (or ``--spectrashade-heatmaps=DIR``)
====================================  ==========================================================

There are no autouse fixtures and no hooks besides the option, so unrelated suites are not
changed. This module imports only the standard library, numpy and pytest; ``spectra`` (and
colour-science), ``engine.rendering`` (numba) and matplotlib are imported on first use, and
``engine/__init__.py`` imports its names lazily, so an unrelated suite's start-up pays for
none of them.

Load it explicitly with ``-p spectrashade`` (the entry point's name), which also works with
``PYTEST_DISABLE_PLUGIN_AUTOLOAD=1``; ``-p engine.testing`` next to the autoloaded entry point
makes pytest register the module twice and stop.

Conventions (docs/design.md, "Numerical conventions"): XYZ on the 0–1 scale; the reference XYZ of a reflectance R under a
light S is the 1 nm integral ``sum(R·S·cmf) / sum(S·ȳ)`` over 400–700 nm
(:func:`spectra.reference_xyz`), or over another range with ``wavelengths=(start, end)``
(``(360, 830)`` matches colour-science's ``sd_to_XYZ``; spectra that stop short of the range are
extended with their end values, as colour-science extrapolates); colour differences are
CIEDE2000 on CIE Lab relative to a stated white (:func:`spectra.delta_e_2000`).
"""

from __future__ import annotations

import builtins
import math
import re
import tempfile
from dataclasses import dataclass
from functools import lru_cache
from pathlib import Path
from typing import Any, Callable, Sequence

import numpy as np

try:  # the helpers work without pytest; the fixtures need it
    import pytest
except ImportError:  # pragma: no cover
    pytest = None

SPACES = ("xyz", "linear_srgb", "srgb")
"""The plugin's own spaces: CIE XYZ (0–1), scene-linear sRGB, encoded sRGB (any case). Any
other name is a colour-science RGB colourspace (``"ACEScg"``, ``"ITU-R BT.2020"``, ...):
linear RGB in it, from the D65-relative XYZ by ``colour.XYZ_to_RGB`` with CAT02
(:mod:`spectra.colourspaces`)."""

DIRECTIONS = ("xyz->rgb", "rgb->xyz", "xyz->xyz", "adaptation", "camera->xyz")
"""What :func:`check_transform` feeds the function and compares its output with."""

DEFAULT_ILLUMINANTS = ("D65", "A", "FL2", "FL11")
"""Illuminants :func:`check_transform` uses unless told otherwise."""

WORST_SHOWN = 5
"""How many of the worst patches or pixels a failure message lists."""

_SPACE_NAMES = {"xyz": "XYZ", "linear_srgb": "linear sRGB", "srgb": "sRGB (encoded)"}

CHARTS = ("colorchecker", "babelcolor", "iso17321", "pmc", "tcs", "tcs2024", "vs", "vs74",
          "rawtoaces", "narrowband", "metamers")
"""Reflectance charts :func:`chart_references` and ``check_transform(reference=...)`` know:
colour-science's datasets by their spectrum-reference prefix (``"colorchecker"`` is the
ColorChecker N Ohta, ``"babelcolor"`` the BabelColor Average, ...), and two generated sets
(:func:`narrowband_reflectances`, :func:`metameric_reflectances`)."""


def _space(space: str) -> str:
    """The plugin's name (``"xyz"``, ``"linear_srgb"``, ``"srgb"``) or a colour-science RGB
    colourspace's canonical name; ValueError otherwise."""
    if isinstance(space, str) and space.lower() in SPACES:
        return space.lower()
    try:
        from spectra.colourspaces import resolve_colourspace

        return resolve_colourspace(space)
    except ValueError as exc:
        raise ValueError(f"space must be one of {', '.join(SPACES)} or a colour-science RGB "
                         f"colourspace: {exc}") from None


def _space_name(space: str) -> str:
    return _SPACE_NAMES.get(space, f"linear {space}")


def _spectra():
    import spectra  # colour-science takes ~2 s to import: only when a helper is used

    return spectra


def _observer(observer: str | None) -> str:
    return _spectra().DEFAULT_OBSERVER if observer is None else observer


def _range(wavelengths: Any, where: str = "wavelengths"):
    """A :class:`spectra.WavelengthRange` from ``(start, end)`` or None (400–700 nm);
    ValueError (a SpectrumError) naming ``where`` for a bad one."""
    return _spectra().wavelength_range(wavelengths, where)


def _readonly(a: np.ndarray) -> np.ndarray:
    a = np.ascontiguousarray(a, dtype=np.float64)
    a.setflags(write=False)
    return a


# ------------------------------------------------------------------------------ references

@dataclass(frozen=True, eq=False)
class References:
    """Spectral ground truth for a set of reflectances under one light.

    Attributes
    ----------
    names : tuple of str, (N,)
        Patch names (the ColorChecker's, or the spectrum references as written).
    reflectances : (N, 301) float64
        Reflectances on the 1 nm grid, 400–700 nm ((N, M) over another ``wavelength_range``).
    xyz : (N, 3) float64
        1 nm reference XYZ of each patch lit head-on by the light at unit luminance
        (:func:`spectra.reference_xyz`): a perfect white diffuser has Y = 1.
    white_xyz : (3,) float64
        XYZ of the perfect white diffuser under the light, i.e. the light's XYZ normalised to
        Y = 1 (over 400–700 nm): the white to compute CIE Lab against.
    illuminant : str
        The light's reference as written (``"D65"``, ``"A"``, ``"blackbody:3200"``, ...).
    observer : str
        The colour matching functions used.
    illuminant_spectrum : (301,) float64
        The light's spectrum on the grid (relative; ``xyz`` normalises it to Y = 1).
    cmfs : (301, 3) float64
        The observer's x̄, ȳ, z̄ on the grid.
    wavelength_range : (start, end) nm
        The range every integral is over: (400, 700) unless ``wavelengths=`` asked for another.

    All arrays are read-only (references are cached and shared); copy before editing.
    """

    names: tuple[str, ...]
    reflectances: np.ndarray
    xyz: np.ndarray
    white_xyz: np.ndarray
    illuminant: str
    observer: str
    illuminant_spectrum: np.ndarray | None = None
    cmfs: np.ndarray | None = None
    wavelength_range: tuple[int, int] = (400, 700)

    def __len__(self) -> int:
        return len(self.names)

    @property
    def wavelengths(self) -> np.ndarray:
        """(301,) nm, the grid of :attr:`reflectances`, :attr:`illuminant_spectrum` and :attr:`cmfs`
        ((M,) over another :attr:`wavelength_range`)."""
        return _range(self.wavelength_range).wavelengths()

    def rgb(self, space: str) -> np.ndarray:
        """(N, 3) of :attr:`xyz` in ``space``: a colour-science RGB colourspace's linear RGB
        (``colour.XYZ_to_RGB`` from D65 with CAT02), or ``"linear_srgb"`` / ``"srgb"``."""
        space = _space(space)
        if space == "xyz":
            return np.array(self.xyz)
        if space == "linear_srgb":
            return self.linear_srgb
        if space == "srgb":
            return self.srgb
        from spectra.colourspaces import xyz_to_rgb

        return xyz_to_rgb(self.xyz, space)

    def sensor_rgb(self, sensor: Any) -> np.ndarray:
        """(N, 3) camera RGB of each patch under the light at unit luminance: the 1 nm
        integral ``sum(R·S·s̄) / sum(S·ȳ)`` against a camera's sensitivities (a
        ``colour.MSDS_CAMERA_SENSITIVITIES`` name, ``{"csv": path}`` or a
        ``MultiSpectralDistributions``), normalised like a render's (one factor: an
        equal-energy radiance of luminance Y has G = Y; docs/colour.md "Camera sensors"):
        what an exact-mode render with ``sensor=`` gives for these patches lit head-on."""
        from spectra.sensors import resolve_sensor, sensor_rgb

        if tuple(self.wavelength_range) != (400, 700):
            raise ValueError("References.sensor_rgb: camera sensors are defined over 400–700 nm "
                             f"only; these references are over {self.wavelength_range}")
        return sensor_rgb(self.reflectances, self.illuminant_spectrum, resolve_sensor(sensor),
                          self.observer)

    @property
    def linear_srgb(self) -> np.ndarray:
        """(N, 3) scene-linear sRGB of :attr:`xyz`, no chromatic adaptation
        (:func:`spectra.xyz_to_linear_srgb`); negative where out of gamut."""
        return _spectra().xyz_to_linear_srgb(self.xyz)

    @property
    def srgb(self) -> np.ndarray:
        """(N, 3) encoded sRGB (IEC 61966-2-1 curve via ``colour.cctf_encoding``) of
        :attr:`linear_srgb`, unclipped."""
        from spectra._colour import colour

        return np.asarray(colour.cctf_encoding(self.linear_srgb, function="sRGB"), dtype=np.float64)

    @property
    def lab(self) -> np.ndarray:
        """(N, 3) CIE L*a*b* of :attr:`xyz` relative to :attr:`white_xyz`."""
        return _spectra().xyz_to_lab(self.xyz, self.white_xyz)

    def index(self, name: str) -> int:
        """Position of the patch called ``name`` (case-insensitive)."""
        lowered = [n.lower() for n in self.names]
        try:
            return lowered.index(str(name).lower())
        except ValueError:
            raise KeyError(f"no patch named {name!r}; patches: {', '.join(self.names)}") from None


def spectral_references(spectra_list: Sequence[Any], illuminant: Any = "D65",
                        observer: str | None = None, *, names: Sequence[str] | None = None,
                        base_dir: str | Path | None = None, wavelengths: Any = None) -> References:
    """Reference XYZ of any list of reflectances under ``illuminant``.

    Parameters
    ----------
    spectra_list
        Spectrum references as in a scene file (``"colorchecker:red"``, ``0.5``,
        ``{"csv": "..."}``, ``{"rgb": [...]}``), ``colour.SpectralDistribution`` objects or
        arrays of 301 values (:func:`spectra.resolve_spectrum`).
    illuminant
        The light, any spectrum reference (``"D65"``, ``"A"``, ``"FL11"``, ``"blackbody:3200"``).
    observer
        A ``colour.MSDS_CMFS`` name; default the CIE 1931 2° observer.
    names
        Patch names (default: the references as written).
    base_dir
        Folder that relative CSV paths are relative to.
    wavelengths
        ``(start, end)`` nm of the integrals (whole numbers in 360–830; default (400, 700)).
    """
    sp = _spectra()
    obs = _observer(observer)
    wr = _range(wavelengths, "spectral_references: wavelengths")
    items = list(spectra_list)
    if not items:
        raise ValueError("spectral_references: the list of spectra is empty")
    resolved = [sp.resolve_spectrum(s, base_dir=base_dir, where=f"spectral_references[{i}]")
                for i, s in enumerate(items)]
    light = sp.resolve_spectrum(illuminant, base_dir=base_dir, where="illuminant")
    if names is None:
        labels = tuple(r.label for r in resolved)
    else:
        labels = tuple(str(n) for n in names)
        if len(labels) != len(resolved):
            raise ValueError(f"spectral_references: {len(labels)} names for {len(resolved)} spectra")
    return _references(labels, np.stack([r.on(wr) for r in resolved]), light, obs, wr)


def _references(labels: tuple[str, ...], reflectances: np.ndarray, light: Any, observer: str,
                wr: Any) -> References:
    """:class:`References` of ``(N, M)`` reflectances on the range ``wr`` under ``light`` (a
    Spectrum)."""
    sp = _spectra()
    xyz = sp.reference_xyz(reflectances, light, observer, wr)
    white = sp.reference_xyz(np.ones(wr.size), light, observer, wr)
    return References(labels, _readonly(reflectances), _readonly(xyz), _readonly(white),
                      light.label, observer, _readonly(light.on(wr)),
                      _readonly(sp.cmfs(observer, wr)), (wr.start, wr.end))


@lru_cache(maxsize=64)
def _colorchecker_cached(illuminant: str, observer: str, wr: Any) -> References:
    sp = _spectra()
    patches = sp.colorchecker_patch_names()
    return spectral_references([f"colorchecker:{p}" for p in patches], illuminant, observer,
                               names=patches, wavelengths=wr)


def colorchecker_references(illuminant: Any = "D65", observer: str | None = None, *,
                            wavelengths: Any = None) -> References:
    """The 24 patches of colour-science's ``"ColorChecker N Ohta"`` under ``illuminant``.

    ``names`` are the patch names in chart order (``"dark skin"``, ..., ``"black 2 (1.5 D)"``),
    4 rows of 6; ``xyz`` the 1 nm reference XYZ; ``white_xyz`` the light's white (Y = 1).
    ``wavelengths=(start, end)`` integrates over another range (default (400, 700); the
    patches' data, 380–780 nm, are extended with their end values beyond).
    Named illuminants are cached (the result is read-only).
    """
    obs = _observer(observer)
    wr = _range(wavelengths, "colorchecker_references: wavelengths")
    if isinstance(illuminant, str):
        return _colorchecker_cached(illuminant, obs, wr)
    sp = _spectra()
    patches = sp.colorchecker_patch_names()
    return spectral_references([f"colorchecker:{p}" for p in patches], illuminant, obs,
                               names=patches, wavelengths=wr)


def narrowband_reflectances(wavelengths: Any = None) -> tuple[tuple[str, ...], np.ndarray]:
    """A generated chart of highly saturated reflectances: 29 band-pass patches (Gaussian,
    FWHM 20 nm, centres 410–690 nm every 10 nm, from 0.02 to 0.9) and 8 band-stop patches
    (the complement, 0.9 down to 0.02, centres 480–620 nm every 20 nm: purples and magentas
    beyond any real chart). Returns (names, (37, 301) reflectances), or (37, M) over the range
    ``wavelengths=(start, end)``."""
    wl = _range(wavelengths).wavelengths()
    sigma = 20.0 / (2.0 * math.sqrt(2.0 * math.log(2.0)))
    names, rows = [], []
    for c in range(410, 691, 10):
        names.append(f"band {c} nm")
        rows.append(0.02 + 0.88 * np.exp(-0.5 * ((wl - c) / sigma) ** 2))
    for c in range(480, 621, 20):
        names.append(f"notch {c} nm")
        rows.append(0.9 - 0.88 * np.exp(-0.5 * ((wl - c) / sigma) ** 2))
    return tuple(names), np.array(rows)


def metameric_reflectances(observer: str | None = None,
                           wavelengths: Any = None) -> tuple[tuple[str, ...], np.ndarray]:
    """The 24 ColorChecker N Ohta patches and, for each, a metamer under D65: the patch plus a
    metameric black (a spectrum with zero XYZ under D65, the projection of a 3-cycle sine onto
    the null space of the D65-weighted CMFs), scaled to stay within [0.01, 0.99]. The pairs
    have the same XYZ under D65 and differ under other lights, so a transform is checked where
    three numbers no longer tell the surfaces apart. Returns (names, (48, 301)), or (48, M)
    over the range ``wavelengths=(start, end)`` (metameric over that range)."""
    sp = _spectra()
    obs = _observer(observer)
    wr = _range(wavelengths)
    wl = wr.wavelengths()
    a = (sp.cmfs(obs, wr) * sp.resolve_spectrum("D65").on(wr)[:, None]).T  # (3, 301)
    patches = sp.colorchecker_patch_names()
    base = np.stack([sp.resolve_spectrum(f"colorchecker:{p}").on(wr) for p in patches])
    wave = np.sin(2 * np.pi * 3 * (wl - wl[0]) / (wl[-1] - wl[0]))
    black = wave - a.T @ np.linalg.solve(a @ a.T, a @ wave)
    black /= np.abs(black).max()
    rows = []
    for r in base:
        room = np.where(black > 0, (0.99 - r) / np.maximum(black, 1e-12),
                        (r - 0.01) / np.maximum(-black, 1e-12))
        rows.append(r + max(0.0, min(0.5, float(room.min()))) * black)
    return tuple(patches) + tuple(f"{p} (metamer)" for p in patches), np.vstack([base, rows])


@lru_cache(maxsize=64)
def _chart_cached(chart: str, illuminant: str, observer: str, wr: Any) -> References:
    return _chart(chart, illuminant, observer, wr)


def _chart(chart: str, illuminant: Any, observer: str, wr: Any) -> References:
    sp = _spectra()
    key = str(chart).strip().lower()
    if key in ("narrowband", "metamers"):
        names, values = (narrowband_reflectances(wr) if key == "narrowband"
                         else metameric_reflectances(observer, wr))
        light = sp.resolve_spectrum(illuminant, where="illuminant")
        return _references(tuple(names), values, light, observer, wr)
    if key not in CHARTS:
        import difflib

        close = difflib.get_close_matches(key, CHARTS, n=3, cutoff=0.5)
        hint = f" (did you mean {', '.join(map(repr, close))}?)" if close else ""
        raise ValueError(f"unknown chart {chart!r}{hint}; charts: {', '.join(CHARTS)}")
    patches = sp.reflectance_set_names(key)
    return spectral_references([f"{key}:{p}" for p in patches], illuminant, observer, names=patches,
                               wavelengths=wr)


def chart_references(chart: str = "colorchecker", illuminant: Any = "D65",
                     observer: str | None = None, *, wavelengths: Any = None) -> References:
    """:class:`References` of a whole chart (:data:`CHARTS`) under ``illuminant``: one of
    colour-science's reflectance datasets (``"colorchecker"`` = ColorChecker N Ohta,
    ``"babelcolor"`` = BabelColor Average, ``"tcs"``, ``"vs"``, ``"pmc"``, ``"rawtoaces"``,
    ...) or a generated set, ``"narrowband"`` (saturated band-pass and band-stop patches) or
    ``"metamers"`` (ColorChecker patches and their metamers under D65).
    ``wavelengths=(start, end)`` integrates over another range (default (400, 700)). Named
    illuminants are cached."""
    obs = _observer(observer)
    wr = _range(wavelengths, "chart_references: wavelengths")
    if isinstance(illuminant, str):
        return _chart_cached(str(chart).strip().lower(), illuminant, obs, wr)
    return _chart(chart, illuminant, obs, wr)


def render_reference(scene_or_path: Any, mode: str = "exact", samples: int | None = None,
                     **overrides: Any):
    """Render a reference image of a scene; returns :class:`engine.rendering.RenderResult`.

    Parameters
    ----------
    scene_or_path
        A :class:`engine.scene.Scene`, a path to a scene file, or a parsed scene ``dict``.
    mode
        ``"exact"``: the 1 nm integral (every spectrum on the 1 nm grid); ``"spectral"``:
        N-sample spectral mode (``samples``, default the scene's); ``"rgb"``: the RGB renderer.
    samples
        N for ``mode="spectral"`` (1–301, or whatever the engine accepts).
    **overrides
        Anything :func:`engine.render` accepts (``width``, ``height``, ``placement``,
        ``wavelengths=(360, 830)``, ``spectrum=True``, ...).

    ``result.xyz`` is the reference XYZ image, ``result.mask`` the covered pixels.
    """
    # Imported here, not at module level: the rasterizer is numba-jitted and the plugin must
    # not pull it into every pytest run.
    from engine.rendering import render
    from engine.scene import Scene, load_scene, scene_from_dict

    if isinstance(scene_or_path, Scene):
        scene = scene_or_path
    elif isinstance(scene_or_path, dict):
        scene = scene_from_dict(scene_or_path)
    else:
        scene = load_scene(scene_or_path)
    if mode == "exact":
        if samples is not None:
            raise ValueError("render_reference: samples= applies to mode='spectral' only; "
                             "mode='exact' integrates on the 1 nm grid")
        return render(scene, mode="exact", **overrides)
    if mode == "spectral":
        return render(scene, mode="spectral", samples=samples, **overrides)
    if mode == "rgb":
        if samples is not None:
            raise ValueError("render_reference: samples= applies to mode='spectral' only")
        return render(scene, mode="rgb", **overrides)
    raise ValueError(f"render_reference: mode must be 'exact', 'spectral' or 'rgb', got {mode!r}")


# ------------------------------------------------------------------------------ ΔE assertions

def to_xyz(values: Any, space: str = "xyz") -> np.ndarray:
    """``(..., 3)`` values in ``space`` → CIE XYZ (0–1), float64.

    ``"linear_srgb"`` uses :func:`spectra.linear_srgb_to_xyz` (no adaptation, D65 white);
    ``"srgb"`` is first decoded with ``colour.cctf_decoding(..., function="sRGB")``; a
    colour-science RGB colourspace (linear RGB) the exact inverse of ``colour.XYZ_to_RGB``
    from D65 with CAT02 (:func:`spectra.colourspaces.rgb_to_xyz`).
    """
    space = _space(space)
    a = np.asarray(values, dtype=np.float64)
    if space == "xyz":
        return a
    if space not in SPACES:
        from spectra.colourspaces import rgb_to_xyz

        return rgb_to_xyz(a, space)
    if space == "srgb":
        from spectra._colour import colour

        a = np.asarray(colour.cctf_decoding(a, function="sRGB"), dtype=np.float64)
    return _spectra().linear_srgb_to_xyz(a)


@dataclass(frozen=True, eq=False)
class DeltaEResult:
    """What :func:`assert_delta_e` found (returned when it passes).

    ``delta_e`` has the leading shape of the inputs ((N,) or (H, W)); NaN where a value is not
    finite or outside ``mask``. The statistics are over the compared, finite values; ``p95`` is
    ``numpy.percentile(..., 95)`` (linear interpolation).
    """

    delta_e: np.ndarray
    mean: float
    median: float
    p95: float
    max: float
    count: int
    non_finite: int
    white_xyz: np.ndarray
    heatmap: Path | None = None


def _fmt(x: float) -> str:
    return "nan" if not math.isfinite(x) else f"{x:.4g}"


def _triple(v: np.ndarray) -> str:
    return "(" + ", ".join(f"{float(x):.5g}" for x in v) + ")"


def _unique_png(folder: Path, stem: str = "delta_e_heatmap") -> Path:
    folder.mkdir(parents=True, exist_ok=True)
    path = folder / f"{stem}.png"
    k = 2
    while path.exists():
        path = folder / f"{stem}_{k}.png"
        k += 1
    return path


def assert_delta_e(actual: Any, expected: Any, *, mean: float | None = None,
                   p95: float | None = None, max: float | None = None,  # noqa: A002
                   white: Any = None, space: str = "xyz", labels: Sequence[str] | None = None,
                   heatmap_dir: str | Path | None = None, mask: Any = None) -> DeltaEResult:
    """Assert that two colour arrays agree to within CIEDE2000 limits.

    Parameters
    ----------
    actual, expected
        Same shape: ``(N, 3)`` patches (or a single ``(3,)`` colour) or ``(H, W, 3)`` images, in
        ``space``.
    mean, p95, max
        Limits on the mean, the 95th percentile and the maximum ΔE2000 (at least one).
    white
        XYZ (3,) of the white CIE Lab is computed against (only its chromaticity and Y are
        used). Default: the sRGB D65 white (Y = 1). For patches under another light pass that
        light's white, e.g. ``References.white_xyz``.
    space
        ``"xyz"`` (0–1 scale), ``"linear_srgb"`` or ``"srgb"`` (encoded; decoded with
        colour-science's sRGB curve), see :func:`to_xyz`.
    labels
        Patch names for the message (patch arrays only; default ``patch 0``, ``patch 1``, ...).
    heatmap_dir
        Folder for the ΔE heatmap written on failure. Default: a new temporary folder (the
        ``delta_e`` fixture binds it to the test's ``tmp_path``).
    mask
        Boolean array of the inputs' leading shape: compare only where True (e.g.
        ``RenderResult.mask``).

    Returns a :class:`DeltaEResult`. On failure raises ``AssertionError`` whose message names
    the failed limits, the mean / median / p95 / max, the worst patches or pixels with both
    values, the white used and the heatmap's path. Any non-finite value fails.
    """
    __tracebackhide__ = True
    sp = _spectra()
    limits = {"mean": mean, "p95": p95, "max": max}
    if all(v is None for v in limits.values()):
        raise ValueError("assert_delta_e: give at least one limit: mean=, p95= or max=")
    _check_limits(limits, "assert_delta_e")
    space = _space(space)
    a = np.asarray(actual, dtype=np.float64)
    e = np.asarray(expected, dtype=np.float64)
    if a.shape != e.shape:
        raise ValueError(f"assert_delta_e: actual has shape {a.shape}, expected {e.shape}")
    if a.shape == (3,):
        a, e = a[None, :], e[None, :]
    if a.ndim not in (2, 3) or a.shape[-1] != 3 or a.shape[0] == 0:
        raise ValueError("assert_delta_e: expected (N, 3) patches or (H, W, 3) images, got shape "
                         f"{a.shape}")
    image = a.ndim == 3
    lead = a.shape[:-1]
    if labels is not None:
        if image:
            raise ValueError("assert_delta_e: labels= names patches; images are reported by pixel")
        labels = [str(x) for x in labels]
        if len(labels) != lead[0]:
            raise ValueError(f"assert_delta_e: {len(labels)} labels for {lead[0]} patches")
    if mask is None:
        keep = np.ones(lead, dtype=bool)
    else:
        keep = np.asarray(mask, dtype=bool)
        if keep.shape != lead:
            raise ValueError(f"assert_delta_e: mask has shape {keep.shape}, expected {lead}")
    if white is None:
        white_xyz = np.asarray(sp.srgb_white_xyz(), dtype=np.float64)
        white_note = "the sRGB D65 white, Y = 1 (the default; pass white= for another light)"
    else:
        white_xyz = np.asarray(white, dtype=np.float64)
        white_note = "as given"

    a_xyz, e_xyz = to_xyz(a, space), to_xyz(e, space)
    with np.errstate(all="ignore"):
        de = sp.delta_e_2000(a_xyz, e_xyz, white_xyz)
    finite = np.isfinite(de) & np.all(np.isfinite(a_xyz), axis=-1) & np.all(np.isfinite(e_xyz), axis=-1)
    de = np.where(finite & keep, de, np.nan)
    bad = keep & ~finite
    n_bad = int(np.count_nonzero(bad))
    values = de[keep & finite]
    if values.size == 0 and n_bad == 0:
        raise ValueError("assert_delta_e: the mask leaves nothing to compare")
    stats = sp.delta_e_statistics(values, empty=math.nan)
    result = DeltaEResult(de, stats["mean"], stats["median"], stats["p95"], stats["max"],
                          int(values.size), n_bad, white_xyz)
    failed = _failed_limits(stats, limits)
    if not failed and n_bad == 0:
        return result
    kind = "pixels" if image else "patches"
    over = f"over {values.size} {kind}" + (f" ({lead[0]}×{lead[1]} image"
                                            f"{', masked' if mask is not None else ''})" if image else "")
    _fail_report(de, bad, keep, a, e, failed=failed, stats=stats, limits=limits, over=over,
                 white_line=f"CIE Lab white: XYZ {_triple(white_xyz)}, {white_note}",
                 space_name=_space_name(space), labels=labels, image=image, lead=lead,
                 heatmap_dir=heatmap_dir)


def _failed_limits(stats: dict[str, float], limits: dict[str, float | None]) -> list[str]:
    return [f"{k} {_fmt(stats[k])} > {v:g}" for k, v in limits.items()
            if v is not None and not stats[k] <= v]


def _check_limits(limits: dict[str, float | None], where: str) -> None:
    for key, v in limits.items():
        if v is not None and (isinstance(v, bool) or not isinstance(v, int | float | np.number)
                              or not math.isfinite(float(v)) or v < 0):
            raise ValueError(f"{where}: {key}= must be a finite number >= 0, got {v!r}")


def _fail_report(de: np.ndarray, bad: np.ndarray, keep: np.ndarray, a: np.ndarray, e: np.ndarray, *,
                 failed: list[str], stats: dict[str, float], limits: dict[str, float | None],
                 over: str, white_line: str, space_name: str, labels: list[str] | None,
                 image: bool, lead: tuple[int, ...], heatmap_dir: Any) -> None:
    """Raise the AssertionError of a failed ΔE check (shared by :func:`assert_delta_e` and
    :func:`check_transform`): the failed limits, the statistics, the white, the worst
    patches or pixels with both values, and the heatmap's path."""
    __tracebackhide__ = True
    kind = "pixels" if image else "patches"
    n_bad = int(np.count_nonzero(bad))
    if n_bad:
        failed = failed + [f"{n_bad} {kind if n_bad > 1 else kind[:-1] if image else 'patch'} with "
                           "non-finite (NaN/Inf) values"]
    folder = Path(heatmap_dir) if heatmap_dir is not None else Path(
        tempfile.mkdtemp(prefix="spectrashade-delta-e-"))
    try:
        heatmap = _write_heatmap(de, bad, keep, folder, labels, stats, limits, image)
        heatmap_line = f"ΔE heatmap: {heatmap}"
    except Exception as exc:  # the assertion's message matters more than the picture
        heatmap_line = f"ΔE heatmap not written ({exc.__class__.__name__}: {exc})"
    order_key = np.where(bad, np.inf, np.where(np.isnan(de), -np.inf, de)).ravel()
    worst = np.argsort(-order_key, kind="stable")[:WORST_SHOWN]
    worst = [int(i) for i in worst if order_key[i] > 0]  # skip uncompared and exact matches
    limit_text = ", ".join(f"{k} {'-' if v is None else f'{v:g}'}" for k, v in limits.items())
    lines = [
        "ΔE2000 check failed: " + "; ".join(failed),
        f"  {over}: mean {_fmt(stats['mean'])}, median {_fmt(stats['median'])}, "
        f"p95 {_fmt(stats['p95'])}, max {_fmt(stats['max'])}   (limits: {limit_text})",
        f"  {white_line}",
        f"  worst {len(worst)} {kind} (ΔE2000, actual vs expected {space_name}):",
    ]
    flat_a, flat_e, flat_de = a.reshape(-1, 3), e.reshape(-1, 3), de.ravel()
    names = []
    for i in worst:
        if image:
            r, c = divmod(i, lead[1])
            names.append(f"pixel (row {r}, col {c})")
        else:
            names.append(labels[i] if labels is not None else f"patch {i}")
    width = builtins.max(len(n) for n in names) if names else 0
    for rank, (i, name) in enumerate(zip(worst, names), start=1):
        d = "non-finite" if bad.ravel()[i] else f"ΔE {flat_de[i]:7.3f}"
        lines.append(f"    {rank}. {name:<{width}}  {d}   actual {_triple(flat_a[i])}   "
                     f"expected {_triple(flat_e[i])}")
    lines.append("  " + heatmap_line)
    raise AssertionError("\n".join(lines))


def _write_heatmap(de: np.ndarray, bad: np.ndarray, keep: np.ndarray, folder: Path,
                   labels: list[str] | None, stats: dict[str, float],
                   limits: dict[str, float | None], image: bool) -> Path:
    """PNG of ΔE per patch (a 4×6 chart for 24 patches, bars otherwise) or per pixel."""
    import matplotlib
    from matplotlib.backends.backend_agg import FigureCanvasAgg  # Agg, no pyplot state
    from matplotlib.figure import Figure

    cmap = matplotlib.colormaps["magma"].with_extremes(bad="#6fa8dc")

    path = _unique_png(folder)
    shown = np.where(bad, np.nan, de)
    top = np.nanmax(shown) if np.any(np.isfinite(shown)) else 1.0
    vmax = builtins.max(float(top), *(v for v in limits.values() if v is not None), 1e-6)
    title = ("ΔE2000: " + ", ".join(f"{k} {_fmt(stats[k])}" for k in ("mean", "median", "p95", "max"))
             + "   limits: " + ", ".join(f"{k} {v:g}" for k, v in limits.items() if v is not None))
    n = de.shape[0]
    if image:
        h, w = de.shape
        fig = Figure(figsize=(builtins.min(12.0, 2.0 + 8.0 * w / builtins.max(h, w)) + 1.5,
                              builtins.min(9.0, 1.5 + 8.0 * h / builtins.max(h, w))), dpi=100)
        FigureCanvasAgg(fig)
        ax = fig.add_subplot()
        im = ax.imshow(np.ma.masked_invalid(shown), cmap=cmap, vmin=0.0, vmax=vmax,
                       interpolation="nearest")
        if np.any(bad):
            rr, cc = np.nonzero(bad)
            ax.scatter(cc, rr, s=10, c="#00e5ff", marker="x", label="non-finite value")
            ax.legend(loc="upper right", fontsize=7)
        ax.set_xlabel("column")
        ax.set_ylabel("row")
        fig.colorbar(im, ax=ax, label="ΔE2000 (blue: not compared)")
    elif n == 24:
        fig = Figure(figsize=(11.0, 6.2), dpi=100)
        FigureCanvasAgg(fig)
        ax = fig.add_subplot()
        grid = shown.reshape(4, 6)
        im = ax.imshow(np.ma.masked_invalid(grid), cmap=cmap, vmin=0.0, vmax=vmax)
        names = labels if labels is not None else [f"patch {i}" for i in range(n)]
        for i in range(n):
            r, c = divmod(i, 6)
            v = grid[r, c]
            text = "non-finite" if bad[i] else ("—" if not keep[i] else f"{v:.2f}")
            dark = not math.isfinite(v) or v < 0.6 * vmax
            ax.text(c, r, f"{names[i]}\n{text}", ha="center", va="center", fontsize=8,
                    color="white" if dark else "black")
        ax.set_xticks([])
        ax.set_yticks([])
        fig.colorbar(im, ax=ax, label="ΔE2000", shrink=0.8)
    else:
        fig = Figure(figsize=(builtins.min(16.0, 3.0 + 0.35 * n), 5.0), dpi=100)
        FigureCanvasAgg(fig)
        ax = fig.add_subplot()
        x = np.arange(n)
        ax.bar(x, np.where(np.isfinite(shown), shown, 0.0), color="#1f77b4")
        if np.any(bad):  # full-height hatched bars, so that a NaN is not mistaken for ΔE 0
            ax.bar(x[bad], np.full(int(np.count_nonzero(bad)), vmax), color="none",
                   edgecolor="#d62728", hatch="//", label="non-finite value")
        for key, style in (("max", "-"), ("p95", "--"), ("mean", ":")):
            if limits[key] is not None:
                ax.axhline(limits[key], color="k", linestyle=style, linewidth=1, label=f"{key} limit")
        ax.legend(fontsize=8)
        if n <= 60:
            ax.set_xticks(x)
            ax.set_xticklabels(labels if labels is not None else [str(i) for i in x],
                               rotation=60, ha="right", fontsize=8)
        ax.set_xlabel("patch")
        ax.set_ylabel("ΔE2000")
    ax.set_title(title, fontsize=9)
    fig.tight_layout()
    fig.savefig(path)
    return path


class DeltaEAssertion:
    """:func:`assert_delta_e` with a default ``heatmap_dir`` (what the ``delta_e`` fixture is)."""

    def __init__(self, heatmap_dir: str | Path):
        self.heatmap_dir = Path(heatmap_dir)

    def __call__(self, actual: Any, expected: Any, **kwargs: Any) -> DeltaEResult:
        __tracebackhide__ = True
        kwargs.setdefault("heatmap_dir", self.heatmap_dir)
        return assert_delta_e(actual, expected, **kwargs)

    def __repr__(self) -> str:
        return f"<delta_e assertion, heatmaps in {self.heatmap_dir}>"


# ------------------------------------------------------------------------------ check_transform

_COMPARED = {
    "xyz->rgb": "fn(reference XYZ) read as {space}, converted to XYZ (no adaptation), against the "
                "reference XYZ: i.e. fn's RGB against the reference linear sRGB, compared as XYZ",
    "rgb->xyz": "fn(reference {space} of each patch) against the reference XYZ",
    "xyz->xyz": "fn(reference XYZ) against the reference XYZ (a transform that should be the "
                "identity, e.g. a round trip)",
    "adaptation": "fn(XYZ under the source illuminant, source white, target white) against the "
                  "spectral XYZ of the same patch under the target illuminant: the adaptation's "
                  "error against spectral ground truth (corresponding colours)",
    "camera->xyz": "fn(camera RGB of each patch, {sensor}) against the reference XYZ: a camera "
                   "input transform against spectral ground truth",
}


@dataclass(frozen=True, eq=False)
class TransformTable:
    """ΔE2000 per patch and illuminant from :func:`check_transform`.

    Attributes
    ----------
    name
        The transform's name (``fn.__name__`` unless given).
    direction
        One of :data:`DIRECTIONS`.
    compared_with
        What was compared with what, in words.
    names : (N,) patch names
    columns : (K,) column labels: the illuminant, or ``"A→D65"`` for adaptations
    illuminants : (K,) the illuminants (sources, for adaptations)
    target
        The adaptation's destination illuminant (None for other directions).
    delta_e : (N, K) ΔE2000 (NaN where fn returned a non-finite value)
    actual_xyz, expected_xyz : (K, N, 3) what was compared, as XYZ
    whites : (K, 3) the CIE Lab white of each column (the illuminant's; the target's for
        adaptations), Y = 1
    observer
        The colour matching functions of the references.
    """

    name: str
    direction: str
    compared_with: str
    names: tuple[str, ...]
    columns: tuple[str, ...]
    illuminants: tuple[str, ...]
    target: str | None
    delta_e: np.ndarray
    actual_xyz: np.ndarray
    expected_xyz: np.ndarray
    whites: np.ndarray
    observer: str

    def _col(self, key: str | int) -> int:
        if isinstance(key, int | np.integer):
            return int(key)
        for seq in (self.columns, self.illuminants):
            if key in seq:
                return seq.index(key)
        raise KeyError(f"no column {key!r}; columns: {', '.join(self.columns)}")

    def __getitem__(self, key: str | int) -> np.ndarray:
        """ΔE per patch (N,) of one column, by illuminant, column label or position."""
        return self.delta_e[:, self._col(key)]

    def _stat(self, fn: Callable[[np.ndarray], float]) -> dict[str, float]:
        out = {}
        for k, c in enumerate(self.columns):
            v = self.delta_e[:, k]
            v = v[np.isfinite(v)]
            out[c] = float(fn(v)) if v.size else math.nan
        return out

    @property
    def mean(self) -> dict[str, float]:
        """Mean ΔE per column."""
        return self._stat(np.mean)

    @property
    def median(self) -> dict[str, float]:
        """Median ΔE per column."""
        return self._stat(np.median)

    @property
    def p95(self) -> dict[str, float]:
        """95th percentile ΔE per column (``numpy.percentile``, linear)."""
        return self._stat(lambda v: np.percentile(v, 95))

    @property
    def max(self) -> dict[str, float]:
        """Maximum ΔE per column."""
        return self._stat(np.max)

    @property
    def overall(self) -> dict[str, float]:
        """mean / median / p95 / max over every patch and column, and the non-finite count."""
        v = self.delta_e[np.isfinite(self.delta_e)]
        return {**_spectra().delta_e_statistics(v, empty=math.nan), "non_finite": int(self.delta_e.size - v.size)}

    def worst(self, n: int = WORST_SHOWN) -> list[tuple[str, str, float]]:
        """The ``n`` largest (patch, column, ΔE), non-finite first."""
        key = np.where(np.isfinite(self.delta_e), self.delta_e, np.inf).ravel()
        order = np.argsort(-key, kind="stable")[:n]
        k = len(self.columns)
        return [(self.names[i // k], self.columns[i % k], float(self.delta_e.ravel()[i]))
                for i in order]

    def summary(self) -> dict[str, dict[str, float]]:
        """``{column: {"mean", "median", "p95", "max"}}``."""
        stats = {"mean": self.mean, "median": self.median, "p95": self.p95, "max": self.max}
        return {c: {s: stats[s][c] for s in stats} for c in self.columns}

    def to_markdown(self, decimals: int = 2, per_patch: bool = True) -> str:
        """A Markdown table: one row per patch (unless ``per_patch=False``), one column per
        illuminant, then mean / median / p95 / max rows and the worst patch."""

        def num(x: float) -> str:
            return "nan" if not math.isfinite(x) else f"{x:.{decimals}f}"

        white_desc = "the target's white" if self.direction == "adaptation" else "each illuminant's white"
        lines = [f"ΔE2000 of {self.name} ({self.direction}): {self.compared_with}. "
                 f"CIE Lab relative to {white_desc} (Y = 1); {self.observer}.", "",
                 "| patch | " + " | ".join(self.columns) + " |",
                 "|---|" + "---:|" * len(self.columns)]
        if per_patch:
            for i, name in enumerate(self.names):
                lines.append(f"| {name} | " + " | ".join(num(x) for x in self.delta_e[i]) + " |")
        for label, stat in (("mean", self.mean), ("median", self.median), ("p95", self.p95),
                            ("max", self.max)):
            lines.append(f"| **{label}** | " + " | ".join(num(stat[c]) for c in self.columns) + " |")
        worst = []
        for k in range(len(self.columns)):
            col = np.where(np.isfinite(self.delta_e[:, k]), self.delta_e[:, k], np.inf)
            worst.append(self.names[int(np.argmax(col))])
        lines.append("| **worst** | " + " | ".join(worst) + " |")
        return "\n".join(lines)

    def __str__(self) -> str:
        return self.to_markdown()


def check_transform(fn: Callable[..., Any], *, illuminants: Sequence[Any] = DEFAULT_ILLUMINANTS,
                    direction: str = "xyz->rgb", reference: Any = "colorchecker",
                    names: Sequence[str] | None = None, target: Any = "D65",
                    space: str = "linear_srgb", observer: str | None = None,
                    name: str | None = None, sensor: Any = None,
                    mean: float | None = None, p95: float | None = None,
                    max: float | None = None,  # noqa: A002
                    heatmap_dir: str | Path | None = None,
                    wavelengths: Any = None) -> TransformTable:
    """Run a colour transform over spectral references and tabulate ΔE2000 per patch and
    illuminant.

    For each illuminant L, the references are the patches' 1 nm XYZ under L at unit luminance
    (:class:`References`), and ``fn`` gets ``(N, 3)`` float64 arrays (writable copies):

    ``"xyz->rgb"``
        ``fn(xyz) -> rgb`` in ``space`` (``"linear_srgb"`` or ``"srgb"`` encoded). The output is
        converted to XYZ (decoded, then the engine's exact sRGB → XYZ matrix, no adaptation) and
        compared with the reference XYZ — the same as comparing it with the reference linear
        sRGB ``spectra.xyz_to_linear_srgb(xyz)``.
    ``"rgb->xyz"``
        ``fn(rgb) -> xyz``, ``rgb`` the reference linear sRGB (or encoded sRGB with
        ``space="srgb"``) of each patch; the output is compared with the reference XYZ.
    ``"xyz->xyz"``
        ``fn(xyz) -> xyz`` compared with the reference XYZ (a transform that should be the
        identity, e.g. an encode/decode round trip).
    ``"adaptation"``
        ``fn(xyz, white_src, white_dst) -> xyz``: ``xyz`` under L, ``white_src`` L's white and
        ``white_dst`` the ``target`` illuminant's white (XYZ, Y = 1). The output is compared with
        the reference XYZ of the same patches under ``target``: this measures the
        adaptation's error against the spectral ground truth (the corresponding colours a
        CAT predicts versus what the surfaces really look like under the target light).
    ``"camera->xyz"``
        ``fn(camera_rgb) -> xyz``: ``camera_rgb`` the patches' camera RGB under L
        (:meth:`References.sensor_rgb` of ``sensor``), compared with the reference XYZ: a
        camera input transform (e.g. a fitted 3×3 matrix) against spectral ground truth.

    CIE Lab is taken relative to L's white (the target's white for adaptations).

    With limits (``mean=``, ``p95=``, ``max=``, over every patch and illuminant), a table
    beyond them fails with the same ``AssertionError`` as :func:`assert_delta_e` (the failed
    limits, the statistics, the worst patches as ``patch @ illuminant`` with both XYZ, a
    heatmap in ``heatmap_dir``); any non-finite output then fails too.

    Parameters
    ----------
    illuminants
        Spectrum references of the lights (for adaptations: the sources).
    reference
        A chart name (:data:`CHARTS`: ``"colorchecker"``, the 24 ColorChecker N Ohta patches,
        ``"babelcolor"``, ``"narrowband"``, ``"metamers"``, ...) or a list of spectrum
        references (reflectances) with optional ``names``.
    target
        Destination illuminant of ``"adaptation"``.
    space
        The RGB of ``"xyz->rgb"`` outputs and ``"rgb->xyz"`` inputs: ``"linear_srgb"``,
        ``"srgb"`` (encoded) or any colour-science RGB colourspace (linear; from D65 with CAT02).
    sensor
        The camera of ``"camera->xyz"`` (a ``colour.MSDS_CAMERA_SENSITIVITIES`` name, ...).
    mean, p95, max
        Optional ΔE2000 limits over the whole table.
    heatmap_dir
        Folder for the heatmap of a failure (the ``check_transform`` fixture: the test's
        ``tmp_path``); default a new temporary folder.
    observer
        Colour matching functions (default CIE 1931 2°).
    name
        Name for the table (default ``fn.__name__``).
    wavelengths
        ``(start, end)`` nm of the references' integrals (default (400, 700); ``(360, 830)``
        is colour-science's ``sd_to_XYZ`` range). Camera references (``"camera->xyz"``) are
        over 400–700 nm only.
    """
    if direction not in DIRECTIONS:
        raise ValueError(f"check_transform: direction must be one of {', '.join(DIRECTIONS)}, "
                         f"got {direction!r}")
    space = _space(space)
    if space == "xyz":
        raise ValueError("check_transform: space must be 'linear_srgb', 'srgb' or an RGB "
                         "colourspace (the direction says where XYZ is)")
    limits = {"mean": mean, "p95": p95, "max": max}
    _check_limits(limits, "check_transform")
    if direction == "camera->xyz":
        if sensor is None:
            raise ValueError("check_transform: direction 'camera->xyz' needs sensor= (a "
                             "colour.MSDS_CAMERA_SENSITIVITIES name, {'csv': path}, ...)")
        from spectra.sensors import resolve_sensor

        sensor = resolve_sensor(sensor, where="check_transform: sensor")
    obs = _observer(observer)
    wr = _range(wavelengths, "check_transform: wavelengths")
    sources = list(illuminants) if not isinstance(illuminants, str) else [illuminants]
    if not sources:
        raise ValueError("check_transform: no illuminants")

    def refs_under(light: Any) -> References:
        if isinstance(reference, str):
            if reference.strip().lower() not in CHARTS:
                raise ValueError("check_transform: reference must be a chart (" + ", ".join(CHARTS)
                                 + f") or a list of spectrum references, got {reference!r}")
            return chart_references(reference, light, obs, wavelengths=wr)
        return spectral_references(reference, light, obs, names=names, wavelengths=wr)

    label = name or getattr(fn, "__name__", None) or repr(fn)
    dst = refs_under(target) if direction == "adaptation" else None
    columns, used, de_cols, actual_all, expected_all, whites = [], [], [], [], [], []
    for light in sources:
        refs = refs_under(light)
        if direction == "adaptation":
            out = fn(np.array(refs.xyz), np.array(refs.white_xyz), np.array(dst.white_xyz))
            expected, white = dst.xyz, dst.white_xyz
            column = f"{refs.illuminant}→{dst.illuminant}"
        else:
            if direction == "rgb->xyz":
                out = fn(np.array(refs.rgb(space)))
            elif direction == "camera->xyz":
                out = fn(np.array(refs.sensor_rgb(sensor)))
            else:
                out = fn(np.array(refs.xyz))
            expected, white = refs.xyz, refs.white_xyz
            column = refs.illuminant
        if column in columns:
            raise ValueError(f"check_transform: illuminant {refs.illuminant!r} given twice")
        try:
            out = np.asarray(out, dtype=np.float64)
        except (TypeError, ValueError):
            raise TypeError(f"check_transform: {label} returned {type(out).__name__}, expected an "
                            f"({len(refs)}, 3) array") from None
        if out.shape != (len(refs), 3):
            raise ValueError(f"check_transform: {label} ({direction}) returned shape {out.shape} "
                             f"under {refs.illuminant}, expected ({len(refs)}, 3)")
        out_xyz = to_xyz(out, space) if direction == "xyz->rgb" else out
        with np.errstate(all="ignore"):
            de = _spectra().delta_e_2000(out_xyz, expected, white)
        de = np.where(np.isfinite(de) & np.all(np.isfinite(out_xyz), axis=-1), de, np.nan)
        columns.append(column)
        used.append(refs.illuminant)
        de_cols.append(de)
        actual_all.append(out_xyz)
        expected_all.append(np.array(expected))
        whites.append(np.array(white))
    patch_names = dst.names if dst is not None else refs.names
    table = TransformTable(
        name=label, direction=direction,
        compared_with=_COMPARED[direction].format(space=_space_name(space),
                                                  sensor=getattr(sensor, "name", sensor)),
        names=tuple(patch_names), columns=tuple(columns), illuminants=tuple(used),
        target=dst.illuminant if dst is not None else None,
        delta_e=_readonly(np.stack(de_cols, axis=1)), actual_xyz=_readonly(np.stack(actual_all)),
        expected_xyz=_readonly(np.stack(expected_all)), whites=_readonly(np.stack(whites)),
        observer=obs)
    if any(v is not None for v in limits.values()):
        _table_limits(table, limits, heatmap_dir)
    return table


def _table_limits(table: TransformTable, limits: dict[str, float | None], heatmap_dir: Any) -> None:
    """:func:`check_transform`'s limits over the whole table, failing like :func:`assert_delta_e`."""
    __tracebackhide__ = True
    de = np.asarray(table.delta_e, dtype=np.float64)  # (N, K) → cells patch-major
    bad = ~np.isfinite(de)
    values = de[~bad]
    stats = _spectra().delta_e_statistics(values, empty=math.nan)
    failed = _failed_limits(stats, limits)
    if not failed and not bad.any():
        return
    n, k = de.shape
    labels = [f"{p} @ {c}" if k > 1 else p for p in table.names for c in table.columns]
    actual = np.moveaxis(np.asarray(table.actual_xyz), 0, 1).reshape(-1, 3)
    expected = np.moveaxis(np.asarray(table.expected_xyz), 0, 1).reshape(-1, 3)
    white = ("the target's white" if table.direction == "adaptation" else "each illuminant's white")
    _fail_report(de.ravel(), bad.ravel(), np.ones(n * k, dtype=bool), actual, expected,
                 failed=failed, stats=stats, limits=limits,
                 over=f"over {values.size} patches × illuminants of {table.name} ({table.direction}, "
                      f"{n} patches, {', '.join(table.columns)})",
                 white_line=f"CIE Lab white: {white} (Y = 1)", space_name="XYZ",
                 labels=labels, image=False, lead=(n * k,), heatmap_dir=heatmap_dir)


# ------------------------------------------------------------------------------ pytest plugin

def _heatmap_root(config: Any) -> str | None:
    value = config.getoption("spectrashade_heatmaps", default=None)
    if not value:
        value = config.getini("spectrashade_heatmaps") or None
    return value


if pytest is not None:

    def pytest_addoption(parser: Any) -> None:
        group = parser.getgroup("spectrashade", "spectrashade colour-transform validation")
        group.addoption("--spectrashade-heatmaps", dest="spectrashade_heatmaps", metavar="DIR",
                        default=None,
                        help="write the ΔE heatmaps of failed delta_e assertions under DIR/<test> "
                             "(default: the test's tmp_path)")
        parser.addini("spectrashade_heatmaps", default="",
                      help="folder for the ΔE heatmaps of failed delta_e assertions "
                           "(default: each test's tmp_path)")

    @pytest.fixture(name="colorchecker_references", scope="session")
    def _colorchecker_references_fixture() -> Callable[..., References]:
        """``colorchecker_references(illuminant="D65", observer=None) -> References``."""
        return colorchecker_references

    @pytest.fixture(name="spectral_references", scope="session")
    def _spectral_references_fixture() -> Callable[..., References]:
        """``spectral_references(spectra_list, illuminant="D65", ...) -> References``."""
        return spectral_references

    @pytest.fixture(name="render_reference", scope="session")
    def _render_reference_fixture() -> Callable[..., Any]:
        """``render_reference(scene_or_path, mode="exact", samples=None, **overrides)``."""
        return render_reference

    @pytest.fixture(name="check_transform")
    def _check_transform_fixture(request: Any, tmp_path: Path) -> Callable[..., TransformTable]:
        """``check_transform(fn, *, illuminants=..., direction=..., mean=, p95=, max=, ...)``
        whose failure heatmaps go to this test's ``tmp_path`` (or ``--spectrashade-heatmaps``)."""
        root = _heatmap_root(request.config)
        folder = (Path(root) / re.sub(r"[^\w.\-]+", "_", request.node.nodeid).strip("_")[-150:]
                  if root else tmp_path)

        def bound(fn: Callable[..., Any], **kwargs: Any) -> TransformTable:
            __tracebackhide__ = True
            kwargs.setdefault("heatmap_dir", folder)
            return check_transform(fn, **kwargs)

        bound.__doc__ = check_transform.__doc__
        return bound

    @pytest.fixture(name="chart_references", scope="session")
    def _chart_references_fixture() -> Callable[..., References]:
        """``chart_references(chart="colorchecker", illuminant="D65", observer=None)``."""
        return chart_references

    @pytest.fixture(name="delta_e")
    def _delta_e_fixture(request: Any, tmp_path: Path) -> DeltaEAssertion:
        """:func:`assert_delta_e` whose heatmaps go to this test's ``tmp_path`` (or
        ``--spectrashade-heatmaps=DIR``/<test id>)."""
        root = _heatmap_root(request.config)
        if root:
            safe = re.sub(r"[^\w.\-]+", "_", request.node.nodeid).strip("_")[-150:]
            return DeltaEAssertion(Path(root) / safe)
        return DeltaEAssertion(tmp_path)

"""Wavelength sampling: how a 1 nm spectrum becomes N values, and how N values become XYZ.

A :class:`Sampling` holds three matrices. For a reflectance ``R`` and a light ``S`` on the
1 nm grid of the sampling's wavelength range (``(301,)`` each over the default 400–700 nm;
``(M,)`` over a range of M values, :class:`~spectra.grid.WavelengthRange`), a sampled
spectrum is ``r = reflectance_operator @ R`` and ``s = light_operator @ S`` (``(N,)`` each), and the XYZ of a per-sample radiance ``L`` is
``L @ xyz_weights`` (``(N, 3)``). The lighting equation is evaluated on the sampled values, so
the XYZ of a diffuse patch lit head-on is ``(r * s) @ xyz_weights``.

Placements (the registry :data:`PLACEMENTS`; a new one is added there):

``box`` (default)
    The 301 nm span [399.5, 700.5] nm covered by the 1 nm grid cells (see :mod:`spectra.grid`;
    the M nm span of another range) is cut into N equal bins of width 301/N nm (M/N nm). A
    spectrum's value for a bin is its average over the bin (the 1 nm data read as piecewise constant), and the XYZ weight of a bin is the
    CMFs' integral over it. Energy is conserved: ``sum(values * bin width)`` is the spectrum's
    integral for any N, so a narrow emission line is never missed. At N = 301 the bins are the
    1 nm cells and the result is exactly the 1 nm reference.
``midpoint``
    Point samples at the bin centres (linear interpolation of the 1 nm data); XYZ weight =
    CMF at the centre × bin width. Exact at N = 301 as well; a line between centres is missed.
``prefiltered``
    Equal bins like ``box``, with each bin's values weighted by the scene's light spectrum
    and the CMFs (spectral prefiltering per bin); see :func:`prefiltered_sampling`.
``rgb``
    Not a wavelength sampling but the classic RGB renderer expressed in the same terms
    (N = 3, linear sRGB channels, docs/design.md "Modes"): a reflectance's sample values are the
    linear sRGB of its XYZ under D65 (Y of D65 = 1), a light's are the linear sRGB of its XYZ,
    and ``xyz_weights`` is the sRGB → XYZ matrix (transposed), so the same kernels and the same
    light normalisation serve both renderers. Built by :func:`rgb_sampling`.
"""

from __future__ import annotations

from dataclasses import dataclass
from functools import lru_cache
from typing import Callable

from ._colour import colour
import numpy as np

from .cmfs import DEFAULT_OBSERVER, cmfs
from .errors import SpectrumError
from .grid import DEFAULT_RANGE, WavelengthRange
from .sources import Spectrum
from .srgb import SRGB_TO_XYZ_MATRIX, SRGB_WHITEPOINT, XYZ_TO_SRGB_MATRIX
from .table_cache import cached


@dataclass(frozen=True)
class Sampling:
    """One way of representing spectra with N numbers.

    Attributes
    ----------
    placement
        Name of the placement (``"box"``, ``"midpoint"``, ``"rgb"``, ...).
    wavelengths
        ``(N,)`` nm: the sample wavelengths (bin centres; for ``rgb`` the dominant
        wavelengths of the sRGB primaries, for labelling only).
    edges
        ``(N + 1,)`` nm: bin edges (for ``rgb``, the grid's two ends and two interior cuts
        between the primaries' dominant wavelengths, for labelling only).
    reflectance_operator, light_operator
        ``(N, 301)``: take a 1 nm reflectance / light spectrum to N sample values.
    xyz_weights
        ``(N, 3)``: XYZ of a per-sample radiance ``L`` is ``L @ xyz_weights``.
    observer
        The colour matching functions the weights were built from.
    weight_operator
        ``(N, 301)`` or None: the weights as an operator on 1 nm functions, so that
        ``xyz_weights`` is ``weight_operator @ cmfs`` (to rounding) and a camera's weights are
        ``weight_operator @ sensitivities`` (:func:`spectra.sensors.sensor_weights`). None for
        the RGB pseudo-sampling.
    wavelength_range
        The :class:`~spectra.grid.WavelengthRange` the operators act on (their second axis has
        its ``size``, 301 by default).
    """

    placement: str
    wavelengths: np.ndarray
    edges: np.ndarray
    reflectance_operator: np.ndarray
    light_operator: np.ndarray
    xyz_weights: np.ndarray
    observer: str = DEFAULT_OBSERVER
    weight_operator: np.ndarray | None = None
    wavelength_range: WavelengthRange = DEFAULT_RANGE

    def __post_init__(self) -> None:
        for a in (self.wavelengths, self.edges, self.reflectance_operator, self.light_operator,
                  self.xyz_weights, self.weight_operator):
            if a is not None:
                a.setflags(write=False)

    @property
    def n(self) -> int:
        """Number of samples N."""
        return int(self.wavelengths.shape[0])

    @property
    def is_spectral(self) -> bool:
        """False for the RGB pseudo-sampling, whose samples are colour channels."""
        return self.placement != "rgb"

    def grid_values(self, values: Spectrum | np.ndarray) -> np.ndarray:
        """A :class:`~spectra.sources.Spectrum`'s values over this sampling's range, or an
        array already on it (``(..., M)``, checked), as float64."""
        if isinstance(values, Spectrum):
            return values.on(self.wavelength_range)
        values = np.asarray(values, dtype=np.float64)
        if values.shape[-1:] != (self.wavelength_range.size,):
            raise SpectrumError(f"a spectrum over {self.wavelength_range} has "
                                f"{self.wavelength_range.size} values, got shape {values.shape}")
        return values

    def sample_reflectance(self, values: Spectrum | np.ndarray) -> np.ndarray:
        """``(..., 301)`` 1 nm reflectance (or a Spectrum) → ``(..., N)`` sample values."""
        return self.grid_values(values) @ self.reflectance_operator.T

    def sample_light(self, values: Spectrum | np.ndarray) -> np.ndarray:
        """``(..., 301)`` 1 nm light spectrum (or a Spectrum) → ``(..., N)`` sample values
        (not normalised)."""
        return self.grid_values(values) @ self.light_operator.T

    def to_xyz(self, radiance: np.ndarray) -> np.ndarray:
        """``(..., N)`` per-sample radiance → ``(..., 3)`` CIE XYZ (same leading shape)."""
        radiance = np.asarray(radiance)
        if radiance.shape[-1] != self.n:
            raise SpectrumError(f"radiance has {radiance.shape[-1]} samples on its last axis; "
                                f"this {self.placement} sampling has {self.n}")
        return radiance @ self.xyz_weights


def _bin_overlaps(n: int, wavelengths: WavelengthRange = DEFAULT_RANGE) -> tuple[np.ndarray, np.ndarray]:
    """``(N, M)`` overlap (nm) of each of N equal bins with each 1 nm cell, and the edges."""
    cells = wavelengths.cell_edges()
    edges = np.linspace(cells[0], cells[-1], n + 1)
    lo = np.maximum(edges[:-1, None], cells[None, :-1])
    hi = np.minimum(edges[1:, None], cells[None, 1:])
    return np.clip(hi - lo, 0.0, None), edges


def box_sampling(n: int, observer: str = DEFAULT_OBSERVER,
                 wavelengths: WavelengthRange = DEFAULT_RANGE) -> Sampling:
    """N equal bins, bin-averaged spectra, CMFs integrated per bin (the default placement)."""
    overlap, edges = _bin_overlaps(n, wavelengths)
    width = edges[1] - edges[0]
    operator = overlap / width
    return Sampling("box", 0.5 * (edges[:-1] + edges[1:]), edges, operator, operator.copy(),
                    overlap @ cmfs(observer, wavelengths), observer, overlap, wavelengths)


def _interpolation_matrix(x: np.ndarray, wavelengths: WavelengthRange = DEFAULT_RANGE) -> np.ndarray:
    """``(len(x), M)`` matrix of linear interpolation of grid data at wavelengths ``x``."""
    grid = wavelengths.wavelengths()
    size = wavelengths.size
    m = np.zeros((x.size, size))
    pos = np.clip(x - grid[0], 0.0, size - 1.0)
    i0 = np.minimum(np.floor(pos).astype(int), size - 2)
    t = pos - i0
    rows = np.arange(x.size)
    m[rows, i0] = 1.0 - t
    m[rows, i0 + 1] += t
    return m


def midpoint_sampling(n: int, observer: str = DEFAULT_OBSERVER,
                      wavelengths: WavelengthRange = DEFAULT_RANGE) -> Sampling:
    """Point samples at the centres of N equal bins; weights = CMF at the centre × bin width."""
    cells = wavelengths.cell_edges()
    edges = np.linspace(cells[0], cells[-1], n + 1)
    centres = 0.5 * (edges[:-1] + edges[1:])
    operator = _interpolation_matrix(centres, wavelengths)
    weights = (operator @ cmfs(observer, wavelengths)) * (edges[1] - edges[0])
    return Sampling("midpoint", centres, edges, operator, operator.copy(), weights, observer,
                    operator * (edges[1] - edges[0]), wavelengths)


def prefiltered_sampling(n: int, observer: str = DEFAULT_OBSERVER,
                         reference: np.ndarray | None = None,
                         wavelengths: WavelengthRange = DEFAULT_RANGE) -> Sampling:
    """N equal bins with spectral prefiltering by the scene's light (Ward & Eydelberg-Vileshin 2002).

    Box sampling averages a reflectance uniformly over a bin, although what reaches the eye
    from that bin is the reflectance weighted by the light and the CMFs. Given a reference
    light S (the scene's lights and ambient, each normalised to its intensity, summed) and
    ĉ = x̄ + ȳ + z̄, with O[b, i] the overlap (nm) of bin b with 1 nm cell i:

    * reflectance value r_b = Σ_i O[b,i]·S_i·ĉ_i·R_i / Σ_i O[b,i]·S_i·ĉ_i (the light- and
      CMF-weighted average of R over the bin);
    * light value s'_b = s_b · Σ_i O[b,i]·ĉ_i·S'_i / Σ_i O[b,i]·ĉ_i·S_i, i.e. a light is carried as
      its ratio to the reference within the bin, times the reference's bin average
      s_b = Σ_i O[b,i]·S_i / width;
    * XYZ weights W_b = Σ_i O[b,i]·S_i·cmf_i / s_b, so that r_b·s_b·W_b reproduces the exact
      bin integral Σ R·S·cmf whenever R is constant over the bin.

    Any reflectance under the reference light itself is exact for constant-per-bin R and
    close otherwise; a light of another spectrum is exact where its ratio to the reference is
    constant within each bin (one set of weights serves every pixel, so in a scene with several
    differently coloured lights a point lit by only one of them is less accurate than under
    the mix). Bins where the reference light is zero fall back to box sampling. Energy is not
    conserved bin by bin (values are weighted averages), but light normalisation still makes
    a white diffuser's Y equal to the light's intensity.
    """
    if reference is None:
        raise SpectrumError("the 'prefiltered' placement needs the scene's light spectrum "
                            "(render() supplies it; from Python pass reference=...)")
    ref = np.asarray(reference, dtype=np.float64)
    size = wavelengths.size
    if ref.shape != (size,) or not np.all(np.isfinite(ref)) or np.any(ref < 0):
        raise SpectrumError(f"the prefiltering reference must be {size} finite values >= 0 "
                            f"(over {wavelengths})")
    overlap, edges = _bin_overlaps(n, wavelengths)
    width = edges[1] - edges[0]
    cmf = cmfs(observer, wavelengths)
    c_hat = cmf.sum(axis=1)
    weight = overlap * (ref * c_hat)[None, :]
    norm = weight.sum(axis=1)
    s_bin = overlap @ ref / width
    ok = (norm > 1e-300 * max(1.0, float(ref.max()))) & (s_bin > 0)
    box_op = overlap / width
    refl = np.where(ok[:, None], weight / np.where(ok, norm, 1.0)[:, None], box_op)
    light = np.where(ok[:, None], overlap * c_hat[None, :] * (s_bin / np.where(ok, norm, 1.0))[:, None],
                     box_op)
    weights = np.where(ok[:, None], (weight / c_hat[None, :].clip(1e-300)) @ cmf
                       / np.where(ok, s_bin, 1.0)[:, None], overlap @ cmf)
    # (weight / ĉ) is O·S; written this way to reuse the product. ĉ can be 0 outside an
    # observer's table (360–389 nm of the 2015 observers): the clip keeps those cells at 0.
    weight_operator = np.where(ok[:, None], (weight / c_hat[None, :].clip(1e-300))
                               / np.where(ok, s_bin, 1.0)[:, None], overlap)
    return Sampling("prefiltered", 0.5 * (edges[:-1] + edges[1:]), edges, refl, light, weights,
                    observer, weight_operator, wavelengths)


def _plain(builder: Callable[..., Sampling]) -> Callable[..., Sampling]:
    def build(n: int, observer: str = DEFAULT_OBSERVER, reference: np.ndarray | None = None,
              wavelengths: WavelengthRange = DEFAULT_RANGE) -> Sampling:
        return builder(n, observer, wavelengths)

    build.__doc__ = builder.__doc__
    return build


PLACEMENTS: dict[str, Callable[..., Sampling]] = {
    "box": _plain(box_sampling),
    "midpoint": _plain(midpoint_sampling),
    "prefiltered": prefiltered_sampling,
}
"""Wavelength placements by name: ``builder(n, observer, reference, wavelengths) -> Sampling``;
``reference`` is the scene's light spectrum on the 1 nm grid of the range ``wavelengths``
(used by scene-adaptive placements only)."""

SCENE_ADAPTIVE = frozenset({"prefiltered"})
"""Placements built from the scene's own spectra (they need ``reference``)."""

_CACHE: dict[tuple, Sampling] = {}


def make_sampling(n: int, placement: str = "box", observer: str = DEFAULT_OBSERVER,
                  reference: np.ndarray | None = None,
                  wavelengths: WavelengthRange = DEFAULT_RANGE) -> Sampling:
    """The :class:`Sampling` for N samples (1 ≤ N ≤ 301, or the size of ``wavelengths``) with
    a named placement, over ``wavelengths`` (default 400–700 nm).

    ``reference`` (``(301,)``, the scene's light over the range) is needed by the placements in
    :data:`SCENE_ADAPTIVE` and ignored by the others. Results are cached.
    Raises :class:`SpectrumError` for N out of range or an unknown placement.
    """
    size = wavelengths.size
    if isinstance(n, bool) or not isinstance(n, int | np.integer):
        raise SpectrumError(f"samples must be a whole number from 1 to {size}, got {n!r}")
    if not 1 <= int(n) <= size:
        raise SpectrumError(f"samples must be from 1 to {size} (the 1 nm grid over "
                            f"{wavelengths}), got {n}")
    builder = PLACEMENTS.get(placement)
    if builder is None:
        raise SpectrumError(f"unknown wavelength placement {placement!r}; known: "
                            + ", ".join(PLACEMENTS))
    ref = None
    if placement in SCENE_ADAPTIVE and reference is not None:
        ref = np.ascontiguousarray(reference, dtype=np.float64)
    key = (int(n), placement, observer, None if ref is None else ref.tobytes(), wavelengths)
    cached = _CACHE.get(key)
    if cached is None:
        if len(_CACHE) > 256:
            _CACHE.clear()
        cached = _CACHE[key] = builder(int(n), observer, ref, wavelengths)
    return cached


make_sampling.cache_clear = _CACHE.clear  # type: ignore[attr-defined]


DEFAULT_RGB_SPACE = "sRGB"
"""The rendering primaries of RGB mode unless another space is asked for (today's renderer)."""

XYZ_SPACE = "XYZ"
"""The rendering "space" whose channels are CIE XYZ itself (matrix = identity, white E)."""


def resolve_rgb_space(name: str) -> str:
    """``"XYZ"`` (any case) or the canonical colour-science name of an RGB colourspace
    (:func:`spectra.colourspaces.resolve_colourspace`, close matches on unknown names)."""
    from .colourspaces import resolve_colourspace

    if isinstance(name, str) and name.strip().lower() in ("xyz", "cie xyz"):
        return XYZ_SPACE
    return resolve_colourspace(name)


def rgb_space_matrices(space: str) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """(M, M⁻¹, k) of a rendering space: M its XYZ → RGB matrix (its own primaries, no chromatic
    adaptation; sRGB: the engine's matrix and exact inverse, :mod:`spectra.srgb`; XYZ: the
    identity) and k (3,) the naive strategy's von Kries factors in that space from D65 to the
    space's white, k = (M·W_space) ⊘ (M·W_D65) with W the whites' XYZ (Y = 1) from their xy:
    exactly 1 for a space whose white is D65 (sRGB, BT.2020, ...)."""
    space = resolve_rgb_space(space)
    return cached("rgb space matrices", space, lambda: _rgb_space_matrices(space))


def _rgb_space_matrices(space: str) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    d65_xy = SRGB_WHITEPOINT
    if space == DEFAULT_RGB_SPACE:
        m, m_inv, white_xy = XYZ_TO_SRGB_MATRIX, SRGB_TO_XYZ_MATRIX, d65_xy
    elif space == XYZ_SPACE:
        m = m_inv = np.eye(3)
        white_xy = np.array([1.0 / 3.0, 1.0 / 3.0])
    else:
        from .colourspaces import colourspace, xyz_to_rgb_matrix

        m = np.asarray(xyz_to_rgb_matrix(space, None))
        m_inv = np.linalg.inv(m)
        white_xy = np.asarray(colourspace(space).whitepoint, dtype=np.float64)
    w_space = np.asarray(colour.xy_to_XYZ(white_xy), dtype=np.float64)
    w_d65 = np.asarray(colour.xy_to_XYZ(d65_xy), dtype=np.float64)
    k = (m @ w_space) / (m @ w_d65)
    if np.allclose(white_xy, d65_xy, rtol=0, atol=1e-12):
        k = np.ones(3)
    return m, m_inv, k


_RGB_CACHE: dict[tuple, Sampling] = {}


def rgb_sampling(observer: str = DEFAULT_OBSERVER, space: str = DEFAULT_RGB_SPACE,
                 prefilter: np.ndarray | None = None,
                 wavelengths: WavelengthRange = DEFAULT_RANGE) -> Sampling:
    """An RGB strategy as a 3-sample :class:`Sampling` (docs/rgb-strategies.md).

    ``space``: the rendering primaries the channel products are taken in ("sRGB", "XYZ" or a
    colour-science RGB colourspace); ``prefilter``: None (naive) or the ``(301,)`` spectrum
    S of the dominant illuminant (Ward & Eydelberg-Vileshin 2002), with M the space's XYZ → RGB
    matrix (:func:`rgb_space_matrices`):

    * naive: reflectance operator diag(k)·M·(cmf·D65/Y_D65)ᵀ, light operator M·cmfᵀ, XYZ
      weights M⁻¹ᵀ (for sRGB, k = 1: today's RGB mode, bit for bit);
    * prefiltered, w = M·cmfᵀ·S / Y_S (the RGB of S at Y = 1): reflectance operator
      diag(1/w)·M·(cmf·S/Y_S)ᵀ (a reflectance's RGB under S, white-balanced so that R ≡ 1 is
      (1, 1, 1)), light operator diag(1/w)·M·cmfᵀ (a light relative to S: S itself is
      (1, 1, 1)·Y_S), XYZ weights (M⁻¹·diag(w))ᵀ (the balance undone, so that a render's XYZ
      is comparable with spectral mode's). A reflectance lit by S alone is then exact.

    Every integral (cmf, D65, S) is taken over ``wavelengths`` (default 400–700 nm).
    """
    space = resolve_rgb_space(space)
    ref = None
    if prefilter is not None:
        ref = np.ascontiguousarray(prefilter, dtype=np.float64)
        size = wavelengths.size
        if ref.shape != (size,) or not np.all(np.isfinite(ref)) or np.any(ref < 0):
            raise SpectrumError(f"the RGB prefilter illuminant must be {size} finite values >= 0 "
                                f"(over {wavelengths})")
    if space == DEFAULT_RGB_SPACE and ref is None:
        return _naive_srgb_sampling(observer, wavelengths)
    key = (observer, space, None if ref is None else ref.tobytes(), wavelengths)
    cached = _RGB_CACHE.get(key)
    if cached is None:
        if len(_RGB_CACHE) > 64:
            _RGB_CACHE.clear()
        cached = _RGB_CACHE[key] = _strategy_sampling(observer, space, ref, wavelengths)
    return cached


rgb_sampling.cache_clear = lambda: (_RGB_CACHE.clear(), _naive_srgb_sampling.cache_clear())  # type: ignore[attr-defined]


def _strategy_sampling(observer: str, space: str, ref: np.ndarray | None,
                       wavelengths: WavelengthRange = DEFAULT_RANGE) -> Sampling:
    from .sources import resolve_spectrum

    cmf = cmfs(observer, wavelengths)
    m, m_inv, k = rgb_space_matrices(space)
    base = _naive_srgb_sampling(observer, wavelengths)
    if ref is None:
        d65 = resolve_spectrum("D65").on(wavelengths)
        reflectance_operator = k[:, None] * (m @ (cmf * (d65 / (d65 @ cmf[:, 1]))[:, None]).T)
        light_operator = m @ cmf.T
        weights = m_inv.T
    else:
        y = float(ref @ cmf[:, 1])
        if not y > 0:
            raise SpectrumError("the RGB prefilter illuminant has no luminance (Y = 0)")
        s = ref / y
        w = m @ (cmf.T @ s)
        if not np.all(np.abs(w) > 1e-12):
            raise SpectrumError(f"the RGB prefilter illuminant has a zero channel in {space} "
                                f"(RGB {list(w)}); it cannot be the white of the render")
        reflectance_operator = (m @ (cmf * s[:, None]).T) / w[:, None]
        light_operator = (m @ cmf.T) / w[:, None]
        weights = (m_inv * w[None, :]).T
    return Sampling("rgb", base.wavelengths.copy(), base.edges.copy(),
                    np.ascontiguousarray(reflectance_operator), np.ascontiguousarray(light_operator),
                    np.ascontiguousarray(weights), observer, None, wavelengths)


@lru_cache(maxsize=8)
def _naive_srgb_sampling(observer: str = DEFAULT_OBSERVER,
                         wavelengths: WavelengthRange = DEFAULT_RANGE) -> Sampling:
    """The classic RGB renderer as a 3-sample :class:`Sampling` (see the module docstring).

    reflectance_operator = M · (cmf · D65 / Y_D65)ᵀ, light_operator = M · cmfᵀ and
    xyz_weights = M⁻¹ᵀ, with M colour-science's sRGB XYZ → RGB matrix (no adaptation; M⁻¹ its
    exact inverse, see :mod:`spectra.srgb`): a
    reflectance's RGB is the linear sRGB of its XYZ under D65, a light's RGB the linear sRGB of
    its XYZ; light normalisation then scales the light to Y = intensity as in spectral mode.
    """
    from .sources import resolve_spectrum

    cmf = cmfs(observer, wavelengths)
    d65 = resolve_spectrum("D65").on(wavelengths)
    m = XYZ_TO_SRGB_MATRIX
    m_inv = SRGB_TO_XYZ_MATRIX
    reflectance_operator = m @ (cmf * (d65 / (d65 @ cmf[:, 1]))[:, None]).T
    light_operator = m @ cmf.T
    dominant = _primary_wavelengths()
    # For labelling only: the channels are R, G, B (decreasing wavelength), the edges increase.
    cells = wavelengths.cell_edges()
    edges = np.array([cells[0], 0.5 * (dominant[2] + dominant[1]),
                      0.5 * (dominant[1] + dominant[0]), cells[-1]])
    return Sampling("rgb", dominant, edges, reflectance_operator, light_operator,
                    np.ascontiguousarray(m_inv.T), observer, None, wavelengths)


def _primary_wavelengths() -> np.ndarray:
    """Dominant wavelengths of the sRGB primaries (R, G, B), nm, relative to D65."""
    return cached("sRGB primary wavelengths", (), _primary_wavelengths_from_colour)


def _primary_wavelengths_from_colour() -> np.ndarray:
    srgb = colour.RGB_COLOURSPACES["sRGB"]
    out = []
    for xy in srgb.primaries:
        wl, _, _ = colour.dominant_wavelength(xy, srgb.whitepoint)
        out.append(abs(float(np.ravel(wl)[0])))
    return np.array(out)

"""Channel tables for the shading kernels: the scene's spectra, sampled and multiplied.

For material m and light L, the kernels need the per-channel products
``A[m] = k_a,m ⊙ I_a``, ``D[m, L] = f_L · k_d,m ⊙ I_L`` and ``S[m, L] = f_L · k_s,m ⊙ I_L``
(:class:`ChannelTables`), where
every spectrum has been brought to the render's :class:`~spectra.Sampling` (reflectances with
its reflectance operator, lights with its light operator and normalised to Y = intensity),
and ``f_L`` is a light's attenuation when it does not depend on distance (folded in here so
that the kernel skips it). Three channel layouts:

``"xyz"``       the products contracted with the sampling's XYZ weights (C = 3): the kernel
                output is CIE XYZ directly (spectral mode without a spectral output);
``"samples"``   the N sample values themselves (C = N; RGB mode: the 3 linear sRGB channels);
``"samples+xyz"`` both, concatenated (C = N + 3): the per-pixel spectrum and its XYZ.

The lights are the kernels' light entries (:func:`engine.lights.light_entries`): an area
light of K samples is K lights of 1/K of its intensity each. A scene with transmitting
materials (kt > 0) is shaded in N samples per pixel ("samples" in RGB mode, "samples+xyz"
otherwise): products of several spectra (kt₁·kt₂·k_d·I_L) do not commute with the
integral, so the XYZ channels are integrated per pixel from the N samples
(``xyz_weights``) instead of being contracted ahead.
"""

from __future__ import annotations

from collections import namedtuple

import numpy as np

from spectra import Sampling, WavelengthRange, normalise_light, resolve_spectrum, spectrum_xyz
from spectra.cmfs import cmfs

from .lights import LightEntries, light_entries
from .scene import Scene
from .textures import TEXTURED_COEFFICIENTS

LAYOUTS = ("xyz", "samples", "samples+xyz")
TABLE_LIMIT = 1e300
"""Largest magnitude a table entry may have (intensities near float64's limit are clamped)."""


ChannelTables = namedtuple("ChannelTables", "ambient diffuse specular background transmit "
                                            "xyz_weights")
ChannelTables.__doc__ = """The kernels' channel tables, float64, C-contiguous: ``ambient``
A = k_a ⊙ I_a (M, C), ``diffuse`` D = f_L · k_d ⊙ I_L and ``specular`` S = f_L · k_s ⊙ I_L
(M, L, C), ``background`` (C,); ``transmit`` kt (M, C) of the materials (1 in the XYZ
channels of "samples+xyz", which are integrated per pixel), or (0, C) in a scene without
transmitting materials; ``xyz_weights`` (N, 3), the sampling's XYZ weights when the XYZ
channels are integrated per pixel (a scene with transmitting materials, spectral and exact
mode), else (0, 3). A namedtuple, so that the numba kernels take it as one argument."""


def channel_tables(ambient, diffuse, specular, background, transmit=None, xyz_weights=None) -> ChannelTables:
    """A :class:`ChannelTables` with no transmission by default (tests build them by hand)."""
    c = np.asarray(background).shape[-1]
    return ChannelTables(ambient, diffuse, specular, background,
                         np.zeros((0, c)) if transmit is None else transmit,
                         np.zeros((0, 3)) if xyz_weights is None else xyz_weights)


def scene_transmits(scene: Scene) -> bool:
    """Whether some object of ``scene`` has a material with kt > 0."""
    used = {o.material for o in scene.objects}
    return any(m.transmits for name, m in scene.materials.items() if name in used)


def constant_attenuation(attenuation: tuple[float, float, float]) -> float | None:
    """The attenuation factor when it does not depend on distance (c2 = c3 = 0), else None."""
    c1, c2, c3 = attenuation
    if c2 == 0.0 and c3 == 0.0:
        return 1.0 if c1 <= 1.0 else 1.0 / c1
    return None


def scene_light_spectrum(scene: Scene, wavelengths: WavelengthRange | None = None) -> np.ndarray:
    """``(301,)`` the light a white diffuser facing every light head-on would receive.

    The sum, on the 1 nm grid of ``wavelengths`` (default the scene's ``render.wavelengths``;
    ``(M,)`` over a range of M values), of every light's spectrum and the ambient spectrum,
    each normalised to its own luminance ``intensity`` (distance attenuation ignored). It is the
    reference of the ``prefiltered`` placement and, integrated, the white of colour
    differences (:func:`scene_white_xyz`).
    """
    wavelengths = scene.render.wavelengths if wavelengths is None else wavelengths
    cmf_y = cmfs(scene.render.observer, wavelengths)[:, 1]
    total = np.zeros(cmf_y.shape[0])
    sources = [(l.spectrum.on(wavelengths), l.intensity) for l in scene.lights]
    sources.append((scene.ambient.spectrum.on(wavelengths), scene.ambient.intensity))
    for values, intensity in sources:
        y = float(values @ cmf_y)
        if intensity > 0 and y > 0:
            total += values * (intensity / y)
    return total


def scene_white(scene: Scene) -> tuple[np.ndarray, str]:
    """The white point for CIE Lab and ΔE of renders of ``scene``, and a description.

    XYZ (3,) of the perfect white diffuser (kd = ka = 1) lit head-on, unattenuated, by every
    light of the scene and by the ambient light at once, 1 nm reference: the integral of
    :func:`scene_light_spectrum`, so Y = the sum of the intensities. A scene with no light at
    all falls back to D65 with Y = 1 (the light the background is seen under).
    """
    observer, wavelengths = scene.render.observer, scene.render.wavelengths
    xyz = spectrum_xyz(scene_light_spectrum(scene), observer, wavelengths)
    parts = [f"{l.spectrum.label} (Y={l.intensity:g})" for l in scene.lights if l.intensity > 0]
    if scene.ambient.intensity > 0:
        parts.append(f"ambient {scene.ambient.spectrum.label} (Y={scene.ambient.intensity:g})")
    if xyz[1] > 0:
        what = "the light" if len(parts) == 1 else "the sum of the lights"
        return xyz, f"white diffuser lit head-on by {what}: " + " + ".join(parts) + ", 1 nm reference"
    d65 = resolve_spectrum("D65").on(wavelengths)
    xyz = spectrum_xyz(d65, observer, wavelengths) / float(d65 @ cmfs(observer, wavelengths)[:, 1])
    return xyz, "no lights: D65 with Y=1 (the background's light)"


def scene_white_xyz(scene: Scene) -> np.ndarray:
    """XYZ (3,) of :func:`scene_white`."""
    return scene_white(scene)[0]


def background_radiance(scene: Scene, sampling: Sampling) -> np.ndarray:
    """``(N,)`` sampled radiance seen where no geometry is.

    The ``background`` spectrum is read as a reflectance lit by D65 of luminance 1, so
    ``background = 0.5`` is a neutral grey of Y = 0.5 and ``background = 1`` is the sRGB white.
    """
    d65 = normalise_light(resolve_spectrum("D65"), 1.0, sampling, label="D65 (background)")
    return sampling.sample_reflectance(scene.render.background) * d65


def scene_textures(scene: Scene) -> list[tuple[str, str]]:
    """``(material, coefficient)`` of every textured coefficient of a material an object uses."""
    used = {o.material for o in scene.objects}
    return [(name, k) for name, m in scene.materials.items() if name in used
            for k in TEXTURED_COEFFICIENTS if k in m.textures]


def scene_spectral_textures(scene: Scene) -> bool:
    """Whether some material an object uses has a spectral texture (per-pixel N samples)."""
    return any(scene.materials[n].textures[k].kind == "spectral" for n, k in scene_textures(scene))


def table_layout(scene: Scene, sampling: Sampling, spectrum: bool) -> str:
    """The channel layout a render of ``scene`` uses: ``samples`` in RGB mode, else ``xyz``,
    or ``samples+xyz`` when the per-pixel spectrum is kept, a material transmits or has a
    spectral texture."""
    if not sampling.is_spectral:
        return "samples"
    return ("samples+xyz" if spectrum or scene_transmits(scene) or scene_spectral_textures(scene)
            else "xyz")


def sampled_lights(scene: Scene, sampling: Sampling,
                   entries: LightEntries) -> tuple[np.ndarray, np.ndarray]:
    """The ambient light (N,) and every light entry (E, N) in ``sampling``, normalised to
    Y = intensity, constant attenuation and area-sample weights folded in."""
    ambient = normalise_light(scene.ambient.spectrum, scene.ambient.intensity, sampling,
                              label=scene.ambient.spectrum.label, where=f"{scene.name}: ambient") \
        if scene.ambient.intensity > 0 else np.zeros(sampling.n)
    per_light = {}
    for i, light in enumerate(scene.lights):
        values = normalise_light(light.spectrum, light.intensity, sampling, label=light.spectrum.label,
                                 where=f"{scene.name}: {light.name}")
        if light.type != "directional":
            f = constant_attenuation(light.attenuation)
            if f is not None:
                values = values * f
        per_light[i] = values
    n_entries = len(entries)
    lights = np.zeros((n_entries, sampling.n))
    for e in range(n_entries):
        w = entries.weight[e]
        lights[e] = per_light[int(entries.source[e])] * w if w != 1.0 else per_light[int(entries.source[e])]
    return ambient, lights


def build_tables(scene: Scene, sampling: Sampling, layout: str = "xyz",
                 entries: LightEntries | None = None,
                 weights: np.ndarray | None = None) -> tuple[ChannelTables, tuple[str, ...]]:
    """Sample every material and light of ``scene`` and build the kernels' channel tables;
    returns them and the material names in the order of their rows (M). ``entries`` are the
    kernels' lights (default :func:`engine.lights.light_entries`). ``weights`` (N, 3) replace
    the sampling's XYZ weights in the contraction (a camera's sensor weights,
    :func:`spectra.sensors.sensor_weights`); lights are normalised to luminance either way."""
    if entries is None:
        entries = light_entries(scene)
    names = tuple(scene.materials)
    mats = [scene.materials[n] for n in names]
    ambient, lights = sampled_lights(scene, sampling, entries)
    n_entries = len(entries)
    k_d, k_s, k_a = (np.array([sampling.sample_reflectance(getattr(m, k))
                               * (0.0 if k in m.textures else 1.0) for m in mats])
                     .reshape(len(mats), sampling.n) for k in ("kd", "ks", "ka"))
    A = k_a * ambient[None, :]
    D = k_d[:, None, :] * lights[None, :, :]
    S = k_s[:, None, :] * lights[None, :, :]
    bg = background_radiance(scene, sampling)
    transmits = scene_transmits(scene)
    per_pixel = transmits or scene_spectral_textures(scene)  # XYZ integrated from N samples
    K = (np.array([sampling.sample_reflectance(m.kt) for m in mats]).reshape(len(mats), sampling.n)
         if transmits else np.zeros((0, sampling.n)))
    contraction = sampling.xyz_weights if weights is None else weights
    weights = np.zeros((0, 3))
    if layout == "xyz":
        if per_pixel:
            raise ValueError("a scene with transmitting materials or spectral textures needs the "
                             "samples or samples+xyz layout (products of spectra are integrated "
                             "per pixel)")
        w = contraction
        A, D, S, bg = A @ w, D @ w, S @ w, bg @ w
        K = np.zeros((0, 3))
    elif layout == "samples+xyz":
        w = contraction
        A = np.concatenate([A, A @ w], axis=-1)
        D = np.concatenate([D, D @ w], axis=-1)
        S = np.concatenate([S, S @ w], axis=-1)
        bg = np.concatenate([bg, bg @ w])
        K = np.concatenate([K, np.ones((K.shape[0], 3))], axis=-1)
        if per_pixel:
            # a writeable copy: the sampling's array is read-only, and numba types a
            # read-only array apart, which would compile every kernel a second time
            weights = np.array(w, dtype=np.float64)
    elif layout != "samples":
        raise ValueError(f"unknown channel layout {layout!r}; known: {LAYOUTS}")
    c = bg.shape[-1]
    # Bound the tables so that a pixel's sum of a few terms cannot overflow float64 (and so
    # can never become Inf or NaN in the kernels); float32 outputs are clamped there.
    A, D, S, bg = (np.clip(np.nan_to_num(a, nan=0.0), -TABLE_LIMIT, TABLE_LIMIT)
                   for a in (A, D, S, bg))
    tables = ChannelTables(np.ascontiguousarray(A.reshape(len(mats), c)),
                           np.ascontiguousarray(D.reshape(len(mats), n_entries, c)),
                           np.ascontiguousarray(S.reshape(len(mats), n_entries, c)),
                           np.ascontiguousarray(bg), np.ascontiguousarray(K.reshape(-1, c)),
                           weights)
    return tables, names


TextureTables = namedtuple("TextureTables", "textures texels material_texture material_basis "
                                            "basis_ambient basis_lights unit_ambient unit_lights")
TextureTables.__doc__ = """The tables of textured coefficients (engine/kernels/texturing.py):
``textures`` the distinct :class:`~engine.textures.Texture` objects (T); ``texels`` per texture
its mip levels in the render's channels, float32 (h, w, K): K = 3 linear RGB for RGB
textures, K = N sample values for spectral ones; ``material_texture`` (M, 3) int64 texture of
ka, kd, ks (−1: none); ``material_basis`` (M,) int64 row of the basis tables (−1: none);
``basis_ambient`` (B, 3, C) = tint_k · B_k ⊙ I_a and ``basis_lights`` (B, 2, L, 3, C) =
tint_k · B_k ⊙ I_L (diffuse, specular; each with its own texture's tint), B_k the uplift
basis (:func:`spectra.sources.rgb_basis`) in the sampling, in the table layout's channels;
``unit_ambient`` (C,) and ``unit_lights`` (L, C): I_a and I_L themselves (the products of a
coefficient 1, which spectral texels scale sample by sample)."""


def _to_layout(products: np.ndarray, layout: str, contraction: np.ndarray) -> np.ndarray:
    """``(..., N)`` sampled products → the layout's C channels, bounded like the tables."""
    if layout == "xyz":
        out = products @ contraction
    elif layout == "samples+xyz":
        out = np.concatenate([products, products @ contraction], axis=-1)
    else:
        out = products
    return np.ascontiguousarray(np.clip(np.nan_to_num(out, nan=0.0), -TABLE_LIMIT, TABLE_LIMIT))


def texture_levels(tex, sampling: Sampling) -> tuple[np.ndarray, ...]:
    """A texture's mip levels in the texel channels the kernels read: an RGB texture's (h, w, 3)
    linear RGB levels as they are (uplifted per pixel through the basis tables), a spectral
    texture's (h, w, n) levels resampled onto the sampling's N samples, float32, by the same
    reflectance operator as a tabulated kd (:func:`engine.textures.spectral_operator`)."""
    if tex.kind == "rgb":
        return tex.levels
    from .textures import spectral_operator

    op = spectral_operator(tex.wavelengths, sampling.reflectance_operator, sampling.wavelength_range)
    return tuple(np.ascontiguousarray(level @ op, dtype=np.float32) for level in tex.levels)


def build_texture_tables(scene: Scene, sampling: Sampling, layout: str, names: tuple[str, ...],
                         entries: LightEntries | None = None,
                         weights: np.ndarray | None = None) -> TextureTables:
    """The :class:`TextureTables` of ``scene``'s textured coefficients, materials in the order
    ``names`` (the tables' rows), in the channels of ``layout`` (:func:`build_tables`).

    The uplift of an RGB texel t is t @ B (B the (3, 301) Mallett–Yuksel basis), linear in
    t, so D[m, L] = kd ⊙ I_L becomes Σ_k t_k·tint_k·(B_k ⊙ I_L): the three products are
    sampled and contracted here, once, and a pixel combines them with its texel (3 × C per
    light instead of C). A spectral texel is resampled to the sampling (its texels here)
    and multiplies I_L sample by sample."""
    from spectra.sources import rgb_basis


    if entries is None:
        entries = light_entries(scene)
    ambient, lights = sampled_lights(scene, sampling, entries)
    contraction = sampling.xyz_weights if weights is None else weights
    basis = sampling.sample_reflectance(rgb_basis(sampling.wavelength_range))  # (3, N)
    n_m, n_l = len(names), len(entries)
    textures: list = []
    index: dict[int, int] = {}
    material_texture = np.full((n_m, 3), -1, dtype=np.int64)
    material_basis = np.full(n_m, -1, dtype=np.int64)
    basis_a, basis_l = [], []
    for row, name in enumerate(names):
        m = scene.materials[name]
        if not m.textures:
            continue
        tints = np.zeros((3, 3))
        for e, key in enumerate(TEXTURED_COEFFICIENTS):
            tex = m.textures.get(key)
            if tex is None:
                continue
            if id(tex) not in index:
                index[id(tex)] = len(textures)
                textures.append(tex)
            material_texture[row, e] = index[id(tex)]
            if tex.kind == "rgb":
                tints[e] = tex.tint
        if tints.any():
            material_basis[row] = len(basis_a)
            tinted = tints[:, :, None] * basis[None, :, :]  # (term, k, N)
            basis_a.append(_to_layout(tinted[0] * ambient[None, :], layout, contraction))
            basis_l.append(np.stack([_to_layout(tinted[e][None, :, :] * lights[:, None, :], layout,
                                                contraction) for e in (1, 2)]))
    c = _to_layout(np.zeros((1, sampling.n)), layout, contraction).shape[-1]
    texels = [texture_levels(tex, sampling) for tex in textures]
    return TextureTables(
        textures, texels, material_texture, material_basis,
        np.ascontiguousarray(np.array(basis_a).reshape(len(basis_a), 3, c)),
        np.ascontiguousarray(np.array(basis_l).reshape(len(basis_l), 2, n_l, 3, c)),
        _to_layout(ambient, layout, contraction), _to_layout(lights, layout, contraction).reshape(n_l, c))


TransmittanceTextures = namedtuple("TransmittanceTextures", "textures texels kt_texture kt_basis")
TransmittanceTextures.__doc__ = """The tables of textured transmittances (``kt = { texture }``,
:func:`engine.kernels.texturing.textured_transmittance`): ``textures`` the distinct
:class:`~engine.textures.Texture` objects (T) and ``texels`` their mip levels in the render's
channels, as in :class:`TextureTables`; ``kt_texture`` (M,) int64 each material's kt texture
(−1: none); ``kt_basis`` (M, 3, C) tint_k · B_k, the uplift basis of its RGB texels in the
sampling (the N samples; 0 in the XYZ channels of ``samples+xyz``, which are integrated from
the samples per pixel)."""


def build_transmittance_textures(scene: Scene, sampling: Sampling, layout: str,
                                 names: tuple[str, ...]) -> TransmittanceTextures | None:
    """The :class:`TransmittanceTextures` of the transmitting materials with a kt texture that
    objects use, materials in the order ``names``; None when there is none. An RGB texel t
    is uplifted like ``{ rgb = t }``: kt = Σ_k t_k·tint_k·B_k with B the Mallett–Yuksel
    basis sampled by the reflectance operator (linear, so the lookup combines three columns
    per channel); a spectral texel is resampled like a spectral kd texture."""
    from spectra.sources import rgb_basis

    from .textures import TRANSMITTANCE

    used = {o.material for o in scene.objects}
    n = sampling.n
    c = n + 3 if layout == "samples+xyz" else n
    kt_texture = np.full(len(names), -1, dtype=np.int64)
    kt_basis = np.zeros((len(names), 3, c))
    textures: list = []
    texels: list = []
    index: dict[int, int] = {}
    basis = None
    for row, name in enumerate(names):
        m = scene.materials[name]
        tex = m.textures.get(TRANSMITTANCE)
        if tex is None or name not in used:
            continue
        if id(tex) not in index:
            index[id(tex)] = len(textures)
            textures.append(tex)
            texels.append(texture_levels(tex, sampling))
        kt_texture[row] = index[id(tex)]
        if tex.kind == "rgb":
            if basis is None:
                basis = sampling.sample_reflectance(rgb_basis(sampling.wavelength_range))  # (3, N)
            kt_basis[row, :, :n] = np.asarray(tex.tint)[:, None] * basis
    if not textures:
        return None
    return TransmittanceTextures(textures, texels, kt_texture, np.ascontiguousarray(kt_basis))

"""Write a :class:`~engine.rendering.RenderResult` to PNG or EXR (chosen by the extension).

* ``.png``: 8-bit, display-mapped RGB (:func:`spectra.display_map`: exposure, then the
  ``srgb`` / ``gamma`` / ``log`` / ``linear`` mapping, per-channel clipping); sRGB unless
  ``colourspace`` names another, which the PNG then signals (cICP and cHRM chunks).
* ``.exr``: scene-linear, never clipped, in one of three layouts (DESIGN.md "EXR outputs"):
  ``rgb`` (R, G, B linear in the output colourspace, with its ``chromaticities``), ``xyz``
  (X, Y, Z) or ``spectral`` (one ``S0.<nm>nm`` channel per sample, Fichet et al. 2021, plus
  R, G, B). Exposure scales EXR values too.

Output colourspaces (:func:`output_rgb`, :mod:`spectra.colourspaces`): the render's XYZ is
relative to D65 and converted with colour-science's ``XYZ_to_RGB`` (CAT ``cat`` to the
space's white); sRGB is the render's own linear sRGB, unchanged.

Spectral EXR units: the engine's radiance is relative, scaled so that a light's luminance is
its ``intensity``. Reading ``intensity`` as a luminance in cd/m², spectral radiance in
W·m⁻²·sr⁻¹·nm⁻¹ is the engine's value divided by K_m = 683 lm/W, which is what the spectral
channels hold, so that ``emissiveUnits = "W.m^-2.sr^-1"`` is true; R, G, B previews stay on
the engine's scale (Y = intensity).

Per-term outputs (``render(..., terms=...)``, :mod:`engine.terms`): an EXR holds each term as
a layer of the same layout's channels, ``<term>.R/G/B`` (rgb and spectral layouts) or
``<term>.X/Y/Z`` (xyz), and in the spectral layout its spectrum as well,
``<term>.S0.<wl>nm`` (same wavelengths and ``spectralScale`` as the main channels); a PNG
output gets one PNG per term next to it, ``out.<term>.png`` (:func:`term_path`),
display-mapped with the same settings.

Every file is written atomically (temporary file in the same folder, then rename): a failed
write leaves an existing file untouched.
"""

from __future__ import annotations

import dataclasses
import os
from typing import Any

import numpy as np

from spectra import display_map

from .atomic import check_output_path
from ..errors import SceneError, spectral_output_error
from ..rendering import RenderResult
from ..scene import OutputSettings

OUTPUT_SUFFIXES = (".png", ".exr")
LUMINOUS_EFFICACY = 683.0
"""K_m, lm/W: maximum luminous efficacy of radiation (CIE), for the spectral EXR units."""
_FLOAT64_MAX = float(np.finfo(np.float64).max)
_FLOAT32_MAX = float(np.finfo(np.float32).max)


def check_output(path: str | os.PathLike, *, layout: str = "rgb", mode: str = "spectral",
                 colourspace: str = "sRGB", display: str = "srgb", sensor: Any = None) -> str:
    """Validate an output path before rendering; returns the suffix (``.png`` / ``.exr``).

    Raises :class:`SceneError` for an unknown extension, a missing or unwritable folder, a
    spectral layout asked of an RGB render, or a PNG in a colourspace (other than sRGB) or
    with a display mapping that a PNG cannot signal (:func:`spectra.colourspaces.png_cicp`),
    and for an XYZ layout or a colourspace asked of a camera-RGB (``sensor``) render.
    """
    suffix = check_output_path(path, OUTPUT_SUFFIXES, where="output")
    if sensor is not None:
        name = getattr(sensor, "name", sensor)
        if suffix == ".exr" and layout == "xyz":
            raise SceneError(f"output: {os.fspath(path)}: a render with sensor {name!r} has camera "
                             "RGB, not XYZ: use --exr-layout rgb (or spectral), or render without "
                             "the sensor for XYZ")
        from spectra.colourspaces import is_srgb

        if not is_srgb(colourspace):
            raise SceneError(f"output: {os.fspath(path)}: a render with sensor {name!r} has camera "
                             f"RGB, which is in no colourspace: --colourspace {colourspace!r} cannot "
                             "apply (convert it with the camera transform under test)")
        return suffix
    if suffix == ".exr" and layout == "spectral" and mode == "rgb":
        raise spectral_output_error(f"output: {os.fspath(path)}")
    if suffix == ".png":
        _png_chunks(colourspace, display, where=f"output: {os.fspath(path)}")
    return suffix


def _png_chunks(colourspace: str, display: str, *, where: str = "output") -> list[tuple[bytes, bytes]]:
    """The colour chunks of a PNG in ``colourspace`` (none for sRGB, as always); SceneError
    naming ``where`` when the PNG could not say its colours."""
    from spectra import SpectrumError
    from spectra.colourspaces import is_srgb, png_chrm, png_cicp

    if is_srgb(colourspace):
        return []
    try:
        cicp = png_cicp(colourspace, display)
    except SpectrumError as exc:
        raise SceneError(f"{where}: colourspace (--colourspace, [render] colourspace): {exc}") from None
    chunks = [(b"cICP", cicp), (b"cHRM", png_chrm(colourspace))]
    if display == "linear":
        chunks.append((b"gAMA", (100000).to_bytes(4, "big")))
    return chunks


def output_rgb(result: RenderResult, **output: Any) -> np.ndarray:
    """``(H, W, 3)`` float32 scene-linear RGB in the output colourspace (``result.output``'s
    ``colourspace`` and ``cat``, or the overrides), before exposure: what an RGB EXR holds.

    sRGB: ``result.rgb`` itself. Another space: ``colour.XYZ_to_RGB(result.xyz, space,
    illuminant=D65, chromatic_adaptation_transform=cat)`` as one 3×3 matrix; with white balance,
    the render's adopted white adapted to the space's white instead (the render's CAT, no
    further adaptation); with ``achromatic``, (Y, Y, Y)."""
    return _output_rgb(result, output_settings(result, **output))


def _output_rgb(result: RenderResult, o: OutputSettings) -> np.ndarray:
    from spectra.colourspaces import balanced_matrix, is_srgb, xyz_to_rgb_matrix

    if is_srgb(o.colourspace) or result.xyz is None:  # sRGB, or camera RGB (no XYZ)
        return result.rgb
    s = result.settings
    if s.achromatic:
        from spectra import luminance_rgb

        return luminance_rgb(result.xyz).astype(np.float32)
    if s.white_balance and result.adopted_white is not None:
        m = balanced_matrix(o.colourspace, result.adopted_white, s.white_balance)
    else:
        m = xyz_to_rgb_matrix(o.colourspace, o.cat)
    with np.errstate(over="ignore", invalid="ignore"):
        rgb = np.asarray(result.xyz, dtype=np.float64) @ m.T
    return np.clip(np.nan_to_num(rgb, nan=0.0), -_FLOAT32_MAX, _FLOAT32_MAX).astype(np.float32)


def _colour_attributes(o: OutputSettings) -> dict[str, str]:
    from spectra.colourspaces import adapts, is_srgb

    if is_srgb(o.colourspace):
        return {}
    attrs = {"spectrashadeColourspace": o.colourspace}
    if adapts(o.colourspace):
        attrs["spectrashadeAdaptation"] = f"{o.cat} from D65"
    return attrs


def output_settings(result: RenderResult, **overrides: Any) -> OutputSettings:
    """``result.output`` with the keyword overrides (None = keep) applied, each checked as it
    is set; an unknown name raises :class:`SceneError` naming the known ones."""
    known = [f.name for f in dataclasses.fields(OutputSettings)]
    unknown = sorted(set(overrides) - set(known))
    if unknown:
        raise SceneError(f"output: unknown option {unknown[0]!r}; known: {', '.join(known)}")
    return dataclasses.replace(result.output, **{k: v for k, v in overrides.items() if v is not None})


def save_result(result: RenderResult, path: str | os.PathLike, **output: Any) -> dict:
    """Write ``result`` to ``path``, as ``result.output`` says with the keyword overrides
    (``display``, ``exposure``, ``gamma``, ``log_min``, ``exr_layout``, ``half``; None keeps).

    Returns what the user should know. PNG: ``{"negative": ..., "over": ...}`` pixels
    clipped by the display mapping. EXR: ``{"clamped", "underflow", "subnormal"}`` value
    counts (values beyond the stored type's range clamped; non-zero values stored as 0;
    values stored as half subnormals, below 6.1e-5, with reduced precision),
    ``"spectral_scale"`` (the power of two the spectral channels of a half spectral EXR were
    multiplied by, recorded in the header as ``spectralScale``; 1.0 otherwise) and
    ``"notes"``, a list of sentences saying what was lost or scaled (empty when nothing).

    With ``result.terms`` (``render(..., terms=...)``), an EXR holds each term as a layer
    (``diffuse.R``, ... or ``diffuse.X``, ...; in the spectral layout also
    ``diffuse.S0.555,000000nm``, ...; the header's ``spectrashadeTerms`` lists them)
    and a PNG output writes ``out.<term>.png`` next to ``out.png`` for each; the PNG counts
    then have ``"terms"``: layer → the file written.
    """
    o = output_settings(result, **output)
    sensor = result.settings.sensor
    suffix = check_output(path, layout=o.exr_layout, mode=result.settings.mode,
                          colourspace=o.colourspace, display=o.display, sensor=sensor)
    if suffix == ".png":
        from spectra import clip_counts

        from .png import write_png

        for layer in result.terms:  # every destination checked before any file is written
            check_output(term_path(path, layer), colourspace=o.colourspace, display=o.display,
                         sensor=sensor)
        rgb = _output_rgb(result, o)
        write_png(path, _display_image(result, o, rgb), metadata=_png_metadata(result, o),
                  chunks=_png_chunks(o.colourspace, o.display))
        counts = clip_counts(rgb, exposure=o.exposure)
        if result.terms:
            counts["terms"] = _save_term_pngs(result, path, o)
        return counts
    from spectra.colourspaces import chromaticities

    from . import exr

    attrs = {"software": "spectrashade", "spectrashadeMode": result.settings.mode,
             "spectrashadePlacement": result.sampling.placement, **_colour_attributes(o)}
    scale = o.exposure
    rgb = _output_rgb(result, o)
    chroma = chromaticities(o.colourspace)
    if sensor is not None:  # camera RGB: no chromaticities claim, the camera named instead
        chroma = None
        attrs.update({"spectrashadeSensor": sensor.name,
                      "spectrashadeSensorNormalisation": sensor.normalisation})
    layers = None
    if result.terms:  # one layer per term, in the layout's own channels (XYZ, or RGB)
        attrs["spectrashadeTerms"] = ",".join(result.terms)
        layers = {k: _exposed(t.xyz if o.exr_layout == "xyz" else _output_rgb(t, o), scale)
                  for k, t in result.terms.items()}
    if o.exr_layout == "rgb":
        stats = exr.write_rgb_exr(path, _exposed(rgb, scale), half=o.half, attributes=attrs,
                                  chromaticities=chroma, layers=layers)
    elif o.exr_layout == "xyz":
        stats = exr.write_xyz_exr(path, _exposed(result.xyz, scale), half=o.half, attributes=attrs,
                                  layers=layers)
    else:
        if result.spectrum is None:
            raise spectral_output_error(f"output: {os.fspath(path)}", missing="spectrum")
        spectral_layers = None
        if result.terms:  # each term's spectrum too: diffuse.S0.555,000000nm, ...
            spectral_layers = {k: _exposed(t.spectrum, scale / LUMINOUS_EFFICACY)
                               for k, t in result.terms.items()}
        stats = exr.write_spectral_exr(path, _exposed(result.spectrum, scale / LUMINOUS_EFFICACY),
                                       result.wavelengths, _exposed(rgb, scale), half=o.half,
                                       attributes=attrs, chromaticities=chroma, layers=layers,
                                       spectral_layers=spectral_layers)
    return {"clamped": stats.clamped, "underflow": stats.underflow, "subnormal": stats.subnormal,
            "spectral_scale": stats.scale, "notes": list(stats.notes)}


def term_path(path: str | os.PathLike, layer: str) -> str:
    """The PNG of a term layer next to ``path``: ``out.png`` → ``out.diffuse.png``."""
    root, ext = os.path.splitext(os.fspath(path))
    return f"{root}.{layer}{ext}"


def _save_term_pngs(result: RenderResult, path: str | os.PathLike, o: OutputSettings) -> dict:
    from .png import write_png

    files = {}
    for layer, term in result.terms.items():
        target = term_path(path, layer)
        write_png(target, _display_image(term, o), metadata={**_png_metadata(term, o),
                                                             "spectrashade:term": layer},
                  chunks=_png_chunks(o.colourspace, o.display))
        files[layer] = target
    return files


def display_image(result: RenderResult, **output: Any) -> np.ndarray:
    """The 8-bit display image of ``result``: ``(H, W, 3)`` uint8 sRGB code values, row 0 at
    the top, exactly what :func:`save_result` writes to a PNG with the same overrides.

    :func:`spectra.display_map` of the scene-linear ``result.rgb`` with ``result.output``'s
    ``display``, ``exposure``, ``gamma`` and ``log_min`` (or the overrides), per-channel
    clipping."""
    o = output_settings(result, **output)
    _png_chunks(o.colourspace, o.display)  # an image that no PNG could label is refused here too
    return _display_image(result, o)


def _display_image(result: RenderResult, o: OutputSettings, rgb: np.ndarray | None = None) -> np.ndarray:
    rgb = _output_rgb(result, o) if rgb is None else rgb
    return display_map(rgb, o.display, exposure=o.exposure, gamma=o.gamma, log_min=o.log_min)


def png_bytes(result: RenderResult, **output: Any) -> bytes:
    """The PNG file :func:`save_result` would write for ``result``, as bytes (for Jupyter's
    ``_repr_png_``)."""
    from .png import encode_png

    o = output_settings(result, **output)
    return encode_png(_display_image(result, o), metadata=_png_metadata(result, o),
                      chunks=_png_chunks(o.colourspace, o.display))


def _png_metadata(result: RenderResult, o: OutputSettings) -> dict[str, str]:
    return {"Software": "spectrashade", "spectrashade:mode": result.settings.mode,
            "spectrashade:samples": str(result.sampling.n),
            "spectrashade:placement": result.sampling.placement,
            "spectrashade:display": o.display,
            **({} if o.colourspace == "sRGB" else {"spectrashade:colourspace": o.colourspace}),
            **({} if result.settings.sensor is None else
               {"spectrashade:sensor": f"{result.settings.sensor.name}: camera RGB, not sRGB"})}


def _exposed(a: np.ndarray, factor: float) -> np.ndarray:
    """``a · factor`` for an EXR, never NaN or Inf: float32 when that stays finite; otherwise
    (a huge exposure overflows float32, and 0 · inf would be NaN) float64, which the EXR
    writer clamps to its stored type and counts."""
    with np.errstate(over="ignore", invalid="ignore"):
        out = a * np.float32(factor)
    if np.isfinite(out).all():
        return out
    with np.errstate(over="ignore"):
        return np.clip(np.asarray(a, dtype=np.float64) * factor, -_FLOAT64_MAX, _FLOAT64_MAX)


"""Camera spectral sensitivities: integrating radiance to camera RGB instead of XYZ.

A sensor is three sensitivity curves r̄, ḡ, b̄ on the 1 nm grid (``(301, 3)``), from
colour-science's ``colour.MSDS_CAMERA_SENSITIVITIES`` (``"Nikon 5100 (NPL)"``, ``"Sigma
SDMerill (NPL)"``) or a CSV of four columns (nm, red, green, blue). A render with a sensor
contracts its channel tables with the sampling's *sensor weights* instead of its XYZ weights
(:func:`sensor_weights`: the same weight operator applied to the sensitivities instead of the
CMFs), so it keeps the XYZ-only contraction and costs nothing per pixel; lights are still
normalised to luminance (with the CMFs).

Normalisation: one common factor k for the three curves, k = Σȳ / Σḡ over the grid (CIE 1931
ȳ), so that an equal-energy radiance of luminance Y has camera G = Y; the ratios between the
channels are the camera's own (no white balance). A white diffuser lit head-on by a light of
luminance 1 therefore has camera G = Σ S·ḡ·k / Σ S·ȳ, close to 1 for daylight.

Alignment: with colour-science's ``align`` and the interpolator the dataset carries (Sprague
for the NPL measurements); curves that stop short of the grid are extended with their end
values, as colour-science extrapolates (the Sigma data end at 680 nm), and
:attr:`Sensor.extended` says so. Overshoot below 0 is set to 0; negative input is an error.
"""

from __future__ import annotations

import csv
import difflib
import os
import warnings
from dataclasses import dataclass
from functools import lru_cache
from pathlib import Path
from typing import Any

from ._colour import colour
import numpy as np

from .cmfs import DEFAULT_OBSERVER, cmfs
from .errors import SpectrumError
from .grid import DEFAULT_RANGE, WAVELENGTH_MAX, WAVELENGTH_MIN


@dataclass(frozen=True)
class Sensor:
    """A camera's sensitivities on the grid.

    Attributes
    ----------
    name
        colour-science's dataset name, or the CSV path as written.
    values
        ``(301, 3)`` float64 r̄, ḡ, b̄ ≥ 0, times the common factor ``scale``.
    scale
        k = Σȳ / Σḡ (raw curves), the one factor all three were multiplied by.
    interpolation
        ``"none"``, ``"sprague"``, ``"cubic spline"`` or ``"linear"`` (how it reached the grid).
    extended
        None, or which ends were extended with the curves' end values (``"680–700 nm"``).
    """

    name: str
    values: np.ndarray
    scale: float
    interpolation: str = "none"
    extended: str | None = None

    def __post_init__(self) -> None:
        self.values.setflags(write=False)

    def __repr__(self) -> str:
        ext = f", extended {self.extended}" if self.extended else ""
        return f"Sensor({self.name!r}, {self.interpolation}{ext})"

    @property
    def normalisation(self) -> str:
        """The normalisation in words, for EXR headers and ``info``."""
        return ("one common factor k = sum(ybar)/sum(gbar) = "
                f"{self.scale:.6g}: an equal-energy radiance of luminance Y has G = Y")


def sensor_names() -> list[str]:
    """colour-science's camera sensitivities (``colour.MSDS_CAMERA_SENSITIVITIES``)."""
    return list(colour.MSDS_CAMERA_SENSITIVITIES)


def _fail(where: str, ref: Any, problem: str) -> SpectrumError:
    prefix = f"{where}: " if where else ""
    return SpectrumError(f"{prefix}sensor {ref!r}: {problem}")


def _hint(word: str) -> str:
    names = {n.lower(): n for n in sensor_names()}
    close = difflib.get_close_matches(word.lower(), list(names), n=3, cutoff=0.3)
    close = close or [low for low in names if word.lower().split()[0:1] and word.lower().split()[0] in low]
    return " (did you mean " + ", ".join(repr(names[c]) for c in close) + "?)" if close else ""


def read_sensor_csv(path: str | os.PathLike, *, where: str = "") -> colour.MultiSpectralDistributions:
    """A CSV of four columns (nm, red, green, blue; an optional header line; ``#`` comments)."""
    path = Path(path)
    try:
        text = path.read_text(encoding="utf-8-sig")
    except FileNotFoundError:
        raise _fail(where, str(path), "file not found") from None
    except (OSError, UnicodeDecodeError) as exc:
        raise _fail(where, str(path), f"cannot read the file ({exc.__class__.__name__}: {exc})") from None
    rows: list[list[float]] = []
    header = False
    for lineno, row in enumerate(csv.reader(text.splitlines()), start=1):
        cells = [c.strip() for c in row if c.strip()]
        if not cells or cells[0].startswith("#"):
            continue
        if len(cells) != 4:
            raise _fail(where, str(path), f"line {lineno}: expected 4 columns (nm, red, green, "
                                          f"blue), found {len(cells)}")
        try:
            rows.append([float(c) for c in cells])
        except ValueError:
            if not rows and not header:
                header = True
                continue
            raise _fail(where, str(path), f"line {lineno}: {', '.join(cells)!r} is not 4 numbers") from None
    if len(rows) < 6:
        raise _fail(where, str(path), f"has {len(rows)} data rows; three sensitivity curves need "
                                      "at least 6 (nm, red, green, blue) rows")
    data = np.array(rows)
    wl = data[:, 0]
    if not np.all(np.isfinite(data)):
        raise _fail(where, str(path), "has NaN or infinite entries")
    if np.any(np.diff(wl) <= 0):
        raise _fail(where, str(path), "wavelengths must be strictly increasing")
    return colour.MultiSpectralDistributions(data[:, 1:], wl, labels=["red", "green", "blue"],
                                             name=str(path))


def _interpolation(msds: colour.MultiSpectralDistributions) -> str:
    wl = np.asarray(msds.wavelengths, dtype=np.float64)
    if np.isin(np.arange(WAVELENGTH_MIN, WAVELENGTH_MAX + 1), wl).all():
        return "none"
    carried = msds.interpolator
    if carried not in (colour.SpragueInterpolator, colour.CubicSplineInterpolator):
        return "linear" if carried is colour.LinearInterpolator else getattr(carried, "__name__", "carried")
    return "sprague" if msds.is_uniform() else "cubic spline"


def _from_msds(msds: colour.MultiSpectralDistributions, name: str, *, where: str) -> Sensor:
    raw = np.asarray(msds.values, dtype=np.float64)
    if raw.ndim != 2 or raw.shape[1] != 3:
        raise _fail(where, name, f"has {raw.shape[-1] if raw.ndim == 2 else 0} curves; a camera "
                                 "has three (red, green, blue)")
    if not np.all(np.isfinite(raw)):
        raise _fail(where, name, "has NaN or infinite values")
    if np.any(raw < 0):
        raise _fail(where, name, "has negative sensitivities")
    lo, hi = float(msds.wavelengths[0]), float(msds.wavelengths[-1])
    ends = []
    if lo > WAVELENGTH_MIN:
        ends.append(f"{WAVELENGTH_MIN:g}–{lo:g} nm")
    if hi < WAVELENGTH_MAX:
        ends.append(f"{hi:g}–{WAVELENGTH_MAX:g} nm")
    interpolation = _interpolation(msds)
    with warnings.catch_warnings():
        warnings.filterwarnings("ignore", message=".*is not uniform", category=Warning)
        values = np.asarray(msds.copy().align(DEFAULT_RANGE.shape).values, dtype=np.float64)
    values = np.maximum(values, 0.0)
    green = float(values[:, 1].sum())
    if not green > 0:
        raise _fail(where, name, "has no green sensitivity over 400–700 nm")
    scale = float(cmfs(DEFAULT_OBSERVER)[:, 1].sum()) / green
    return Sensor(name, np.ascontiguousarray(values * scale), scale, interpolation,
                  " and ".join(ends) or None)


@lru_cache(maxsize=None)
def _named(name: str) -> Sensor:
    return _from_msds(colour.MSDS_CAMERA_SENSITIVITIES[name], name, where="")


def resolve_sensor(ref: Any, *, base_dir: str | os.PathLike | None = None, where: str = "") -> Sensor:
    """A :class:`Sensor` from a colour-science name (any case), ``{"csv": path}`` (relative to
    ``base_dir``), a ``colour.MultiSpectralDistributions`` of three curves, or a Sensor.
    :class:`SpectrumError` naming ``where`` and listing close names otherwise."""
    if isinstance(ref, Sensor):
        return ref
    if isinstance(ref, str):
        names = {n.lower(): n for n in sensor_names()}
        name = names.get(" ".join(ref.split()).lower())
        if name is None:
            raise _fail(where, ref, "is not a camera colour-science knows" + _hint(ref)
                        + "; colour.MSDS_CAMERA_SENSITIVITIES has "
                        + ", ".join(repr(n) for n in sensor_names())
                        + ", or give { csv = \"file.csv\" } with columns nm, red, green, blue")
        return _named(name)
    if isinstance(ref, dict):
        if set(ref) != {"csv"} or not isinstance(ref["csv"], str | os.PathLike):
            raise _fail(where, ref, "a sensor table is { csv = \"file.csv\" } (columns nm, red, "
                                    "green, blue)")
        path = Path(ref["csv"])
        if not path.is_absolute() and base_dir is not None:
            path = Path(base_dir) / path
        return _from_msds(read_sensor_csv(path, where=where), str(ref["csv"]), where=where)
    if isinstance(ref, colour.MultiSpectralDistributions):
        return _from_msds(ref, ref.name, where=where)
    raise _fail(where, ref, "expected a colour-science camera name (e.g. 'Nikon 5100 (NPL)'), "
                            "{ csv = \"file.csv\" } or a MultiSpectralDistributions of 3 curves")


def sensor_weights(sampling: Any, sensor: Sensor) -> np.ndarray:
    """``(N, 3)``: camera RGB of a per-sample radiance ``L`` is ``L @ sensor_weights`` — the
    sampling's weight operator (``(N, 301)``, whose product with the CMFs is its XYZ weights)
    applied to the sensitivities. SpectrumError for the RGB pseudo-sampling."""
    if not sampling.is_spectral or sampling.weight_operator is None:
        raise SpectrumError("a camera sensor needs spectral or exact mode: RGB mode has no "
                            "spectra to integrate against the sensitivities")
    return np.ascontiguousarray(sampling.weight_operator @ sensor.values)


def sensor_rgb(reflectances: np.ndarray, light: np.ndarray, sensor: Sensor,
               observer: str = DEFAULT_OBSERVER) -> np.ndarray:
    """1 nm camera RGB of diffuse reflectances ``(..., 301)`` lit head-on by ``light`` (301,)
    of unit luminance: ``sum(R·S·s̄) / sum(S·ȳ)`` with the normalised sensitivities — what a
    render with this sensor gives in exact mode."""
    s = np.asarray(light, dtype=np.float64)
    y = float(s @ cmfs(observer)[:, 1])
    if not y > 0:
        raise SpectrumError("light has zero luminance over 400–700 nm")
    return (np.asarray(reflectances, dtype=np.float64) * s) @ sensor.values / y


__all__ = ["Sensor", "read_sensor_csv", "resolve_sensor", "sensor_names", "sensor_rgb",
           "sensor_weights"]

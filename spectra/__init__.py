"""spectrashade's colour side: spectra, wavelength sampling, colorimetry, display mapping.

This package never imports :mod:`engine`. Nor does importing it import colour-science: that
happens on first use, and not at all when the table cache holds what a render needs
(:mod:`spectra._colour`, :mod:`spectra.table_cache`).
"""

from .cmfs import DEFAULT_OBSERVER, XYZ_OBSERVERS, cmfs, observer_names, xyz_observer
from .colorimetry import (
    linear_srgb_to_xyz,
    luminance_rgb,
    normalise_light,
    reference_xyz,
    sampled_luminance,
    spectral_to_xyz,
    spectrum_xyz,
    srgb_white_xyz,
    white_balance,
    xyz_to_linear_srgb,
)
from .difference import delta_e_2000, delta_e_statistics, xyz_to_lab
from .display import DISPLAY_MAPPINGS, clip_counts, display_map, encode, encode_log, log_levels
from .errors import SpectrumError
from .grid import (DEFAULT_RANGE, FULL_RANGE, GRID_SIZE, WAVELENGTH_MAX, WAVELENGTH_MIN,
                   WavelengthRange, wavelength_grid, wavelength_range)
from .sampling import PLACEMENTS, Sampling, make_sampling, rgb_sampling
from .sources import (REFLECTANCE_SETS, Spectrum, colorchecker_patch_names, illuminant_names,
                      light_source_names, named_light, reflectance_set_names, resolve_spectrum)

__all__ = [
    "DEFAULT_OBSERVER", "DEFAULT_RANGE", "DISPLAY_MAPPINGS", "FULL_RANGE", "WavelengthRange",
    "wavelength_range", "REFLECTANCE_SETS", "light_source_names", "named_light",
    "reflectance_set_names", "GRID_SIZE", "PLACEMENTS", "SHAPE", "WAVELENGTH_MAX",
    "WAVELENGTH_MIN", "Sampling", "Spectrum", "SpectrumError", "clip_counts", "cmfs",
    "colorchecker_patch_names", "delta_e_2000", "delta_e_statistics", "display_map", "encode", "encode_log", "illuminant_names",
    "linear_srgb_to_xyz", "log_levels", "luminance_rgb", "make_sampling", "normalise_light",
    "observer_names", "reference_xyz", "resolve_spectrum", "rgb_sampling", "sampled_luminance",
    "spectral_to_xyz", "spectrum_xyz", "srgb_white_xyz", "wavelength_grid", "white_balance",
    "xyz_to_lab", "xyz_to_linear_srgb", "XYZ_OBSERVERS", "xyz_observer",
]


def __getattr__(name: str):
    if name == "SHAPE":  # a colour-science object: made (importing colour-science) on first use
        from .grid import SHAPE

        return SHAPE
    raise AttributeError(f"module {__name__!r} has no attribute {name!r}")
